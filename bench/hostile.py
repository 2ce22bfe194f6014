#!/usr/bin/env python3
"""Hostile and degenerate input against the CLI (issue #19): builds each bad input, runs the
command under a 6 GiB address-space cap and a 120 s timeout, and prints one markdown row per case:
exit code (or signal / timeout), wall seconds, peak RSS, and the first error line.

usage: hostile.py [--bin target/release/spheremosaic] [--work /tmp/hostile] [--only SUBSTR]
Needs numpy and Pillow for the JPEG photos (the bench venv: P=$(../shared/bench/setup.sh | tail -1)).
"""
import argparse, io, json, os, re, resource, shutil, struct, subprocess, sys, time, zlib

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
HERE = os.path.dirname(os.path.abspath(__file__))
ap.add_argument("--bin", default=os.path.join(HERE, "..", "target", "release", "spheremosaic"))
ap.add_argument("--work", default="/tmp/hostile")
ap.add_argument("--only", default="")
ap.add_argument("--timeout", type=float, default=120)
args = ap.parse_args()
BIN = os.path.abspath(args.bin)
W = args.work
CAP = 6 << 30


def png(width, height, color_type, rows_bytes, depth=8):
    """A PNG with IHDR (width, height) and IDAT = zlib(rows_bytes)."""
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, depth, color_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", rows_bytes) + chunk(b"IEND", b"")


def zeros_zlib(n, level=9):
    c = zlib.compressobj(level)
    out, block = [], b"\0" * (1 << 20)
    while n > 0:
        k = min(n, len(block))
        out.append(c.compress(block[:k]))
        n -= k
    out.append(c.flush())
    return b"".join(out)


def setup():
    if os.path.isdir(W):
        shutil.rmtree(W)
    os.makedirs(W)
    run_quiet([BIN, "synth", f"{W}/s8", "--grid", "0:8", "--hfov", "70", "--width", "160",
               "--height", "120", "--seed", "3"])
    # JPEG copies of the set (truncated below), with cameras.json naming them.
    from PIL import Image
    os.makedirs(f"{W}/j8")
    init = json.load(open(f"{W}/s8/init.json"))
    for e in init["images"]:
        jn = e["name"].replace(".png", ".jpg")
        Image.open(f"{W}/s8/{e['name']}").convert("RGB").save(f"{W}/j8/{jn}", quality=92)
        e["name"] = jn
    json.dump(init, open(f"{W}/j8/init.json", "w"), indent=1)
    jpg = open(f"{W}/j8/img_000.jpg", "rb").read()
    for pct in (10, 50, 90):
        d = f"{W}/jt{pct}"
        shutil.copytree(f"{W}/j8", d)
        open(f"{d}/img_003.jpg", "wb").write(jpg[: len(jpg) * pct // 100])
    # 1. decompression bombs: a 100000² PNG of a few zero rows; a JPEG whose SOF says 65535²;
    # a valid 30000² grayscale PNG.
    bomb = png(100000, 100000, 6, zeros_zlib(8 * (1 + 4 * 100000)))
    mk_set("bomb", "img_003.png", bomb)
    b = bytearray(jpg)
    i = 2
    while i < len(b):
        marker = b[i + 1]
        if marker in (0xC0, 0xC1, 0xC2):
            b[i + 5:i + 9] = struct.pack(">HH", 65535, 65535)
            break
        i += 2 + struct.unpack(">H", b[i + 2:i + 4])[0]
    big = bytes(b) + jpg[len(jpg) // 2:] * 4  # ~38 KB of scan data
    mk_set("sof", "img_003.png", big)
    mk_set("gray30k", "img_003.png", png(30000, 30000, 0, zeros_zlib(30000 * 30001)))
    # 6. a FIFO and a symlink to /dev/zero named .png
    shutil.copytree(f"{W}/s8", f"{W}/fifo")
    os.remove(f"{W}/fifo/img_003.png")
    os.mkfifo(f"{W}/fifo/img_003.png")
    shutil.copytree(f"{W}/s8", f"{W}/zero")
    os.remove(f"{W}/zero/img_003.png")
    os.symlink("/dev/zero", f"{W}/zero/img_003.png")
    # 4. .pto with non-finite yaw, cameras.json with absurd numbers
    run_quiet([BIN, "pto", f"{W}/s8/init.json", f"{W}/s8", "-o", f"{W}/s8/init.pto"])
    pto = open(f"{W}/s8/init.pto").read().splitlines()
    for tag, y in (("nan", "nan"), ("inf", "inf"), ("big", "1e308")):
        lines, k = [], 0
        for ln in pto:
            if ln.startswith("i "):
                if k == 2:
                    ln = " ".join(("y" + y) if t.startswith("y") else t for t in ln.split(" "))
                k += 1
            lines.append(ln)
        open(f"{W}/s8/y{tag}.pto", "w").write("\n".join(lines) + "\n")
    def variant(name, fn):
        c = json.load(open(f"{W}/s8/init.json"))
        fn(c)
        open(f"{W}/s8/{name}.json", "w").write(json.dumps(c, indent=1))
    variant("vig", lambda c: c.__setitem__("vignetting", [1e300, 0, 0]))
    variant("k2", lambda c: c["intrinsics"].__setitem__("k2", 1e6))
    variant("f1e-9", lambda c: c["images"][2].__setitem__("f", 1e-9))
    variant("dup", lambda c: c["images"][5].__setitem__("name", c["images"][2]["name"]))
    variant("q1e200", lambda c: c["images"][1].__setitem__("q", [1e200, 1e200, 0, 0]))
    variant("fsmall", lambda c: c["intrinsics"].__setitem__("f", 1e-300))
    variant("nl", lambda c: c["images"][1].__setitem__("name", 'a.png"\ni w1 h1 n"/etc/passwd'))
    variant("nl2", lambda c: c["images"][1].__setitem__("name", "a\nb.png"))
    variant("up", lambda c: c["images"][1].__setitem__("name", "../s8/img_001.png"))
    variant("abs", lambda c: c["images"][1].__setitem__("name", f"{W}/s8/img_001.png"))


def mk_set(name, photo, data):
    shutil.copytree(f"{W}/s8", f"{W}/{name}")
    open(f"{W}/{name}/{photo}", "wb").write(data)


def run_quiet(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def cap():
    resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))


def run(cmd):
    t = time.time()
    rss = f"{W}/rss.txt"
    p = subprocess.Popen(["/usr/bin/time", "-f", "%M", "-o", rss] + cmd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, preexec_fn=cap, cwd=W,
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=args.timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, 9)
        p.communicate()
        return "timeout", args.timeout, float("nan"), ""
    rc = p.returncode
    text = open(rss).read()
    m = re.search(r"terminated by signal (\d+)", text)
    code = f"signal {m.group(1)}" if m else str(rc)
    mb = int(text.split()[-1]) / 1024 if text.split() else float("nan")
    lines = [l for l in err.decode(errors="replace").splitlines() if l.strip() and "level " not in l]
    first = next((l for l in lines if "error" in l.lower() or "panick" in l.lower() or "memory" in l.lower()), lines[-1] if lines else "")
    return code, time.time() - t, mb, first


ALIGN = ["align", "--grid", "0:8", "--hfov", "70", "-q"]
S8 = f"{W}/s8"
CASES = [
    ("1 PNG header 100000² (1 KB)", ALIGN + [f"{W}/bomb", "-o", f"{W}/o.json"]),
    ("1 JPEG SOF 65535² (38 KB)", ALIGN + [f"{W}/sof", "-o", f"{W}/o.json"]),
    ("1 valid 30000² grayscale PNG (875 KB)", ALIGN + [f"{W}/gray30k", "-o", f"{W}/o.json"]),
    ("2 render --width 10000000", ["render", f"{S8}/truth.json", S8, "--width", "10000000", "-o", f"{W}/o.png"]),
    ("2 seams --width 10000000", ["seams", f"{S8}/truth.json", S8, "--width", "10000000"]),
    ("2 synth --width 10000000", ["synth", f"{W}/big", "--width", "10000000", "--height", "100"]),
    ("2 render --width 0", ["render", f"{S8}/truth.json", S8, "--width", "0", "-o", f"{W}/o.png"]),
    ("2 render --width 1", ["render", f"{S8}/truth.json", S8, "--width", "1", "-o", f"{W}/o.png"]),
    ("2 render --width 3", ["render", f"{S8}/truth.json", S8, "--width", "3", "-o", f"{W}/o.png"]),
    ("3 JPEG cut at 10 %", ["align", f"{W}/jt10", "--init", f"{W}/jt10/init.json", "-q", "-o", f"{W}/o.json"]),
    ("3 JPEG cut at 50 %", ["align", f"{W}/jt50", "--init", f"{W}/jt50/init.json", "-q", "-o", f"{W}/o.json"]),
    ("3 JPEG cut at 90 %", ["align", f"{W}/jt90", "--init", f"{W}/jt90/init.json", "-q", "-o", f"{W}/o.json"]),
    ("4 .pto ynan", ["align", S8, "--init", f"{S8}/ynan.pto", "-q", "-o", f"{W}/o.json"]),
    ("4 .pto yinf", ["align", S8, "--init", f"{S8}/yinf.pto", "-q", "-o", f"{W}/o.json"]),
    ("4 .pto y1e308", ["align", S8, "--init", f"{S8}/ybig.pto", "-q", "-o", f"{W}/o.json"]),
    ("4 render --yaw nan", ["render", f"{S8}/truth.json", S8, "--width", "256", "--yaw", "nan", "-o", f"{W}/o.png"]),
    ("4 grid 0:8:1e308", ["align", S8, "--grid", "0:8:1e308", "--hfov", "70", "-q", "-o", f"{W}/o.json"]),
    ("4 grid step 1e-300", ["align", S8, "--grid", "0:8:0:1e-300", "--hfov", "70", "-q", "-o", f"{W}/o.json"]),
    ("4 vignetting 1e300", ["align", S8, "--init", f"{S8}/vig.json", "-q", "-o", f"{W}/o.json"]),
    ("4 k2 1e6", ["align", S8, "--init", f"{S8}/k2.json", "-q", "-o", f"{W}/o.json"]),
    ("4 per-photo f 1e-9", ["align", S8, "--init", f"{S8}/f1e-9.json", "-q", "-o", f"{W}/o.json"]),
    ("4 --huber nan", ALIGN + [S8, "--huber", "nan", "-o", f"{W}/o.json"]),
    ("4 --focal-sweep -1", ALIGN + [S8, "--focal-sweep=-1", "-o", f"{W}/o.json"]),
    ("4 --levels 0", ALIGN + [S8, "--levels", "0", "-o", f"{W}/o.json"]),
    ("4 --hfov nan", ["align", S8, "--grid", "0:8", "--hfov", "nan", "-q", "-o", f"{W}/o.json"]),
    ("5 duplicate names", ["align", S8, "--init", f"{S8}/dup.json", "-q", "-o", f"{W}/o.json"]),
    ("6 FIFO named .png", ALIGN + [f"{W}/fifo", "-o", f"{W}/o.json"]),
    ("6 symlink to /dev/zero", ALIGN + [f"{W}/zero", "-o", f"{W}/o.json"]),
    ("8 .pto export, name with \\n and \"", ["pto", f"{S8}/nl.json", S8, "-o", f"{W}/nl.pto"]),
    ("8 .pto export, name with \\n", ["pto", f"{S8}/nl2.json", S8, "-o", f"{W}/nl2.pto"]),
    ("9 -o into a missing, unwritable place", ALIGN + [S8, "-o", "/proc/none/o.json"]),
    ("9 render -o x.bmp", ["render", f"{S8}/truth.json", S8, "--width", "8192", "-o", f"{W}/x.bmp"]),
    ("9 stitch -o x.bmp", ["stitch", S8, "--grid", "0:8", "--hfov", "70", "-q", "-o", f"{W}/x.bmp"]),
    ("11 --levels 50", ALIGN + [S8, "--levels", "50", "-o", f"{W}/o.json"]),
    ("11 q [1e200, 1e200, 0, 0]", ["align", S8, "--init", f"{S8}/q1e200.json", "-q", "-o", f"{W}/o.json"]),
    ("11 f 1e-300", ["align", S8, "--init", f"{S8}/fsmall.json", "-q", "-o", f"{W}/o.json"]),
    ("11 render --seam 0,0", ["render", f"{S8}/truth.json", S8, "--seam", "0,0", "-o", f"{W}/o.png"]),
    ("12 name ../s8/img_001.png", ["align", S8, "--init", f"{S8}/up.json", "-q", "-o", f"{W}/o.json"]),
    ("12 absolute name", ["align", S8, "--init", f"{S8}/abs.json", "-q", "-o", f"{W}/o.json"]),
]


def main():
    setup()
    print(f"| case | exit | s | MB | stderr |\n|---|---|---|---|---|")
    for label, cmd in CASES:
        if args.only and args.only not in label:
            continue
        code, secs, mb, first = run([BIN] + cmd)
        if label.startswith("2 render --width") and code == "0" and os.path.exists(f"{W}/o.png"):
            from PIL import Image
            first += f" [wrote {Image.open(f'{W}/o.png').size}]"
            os.remove(f"{W}/o.png")
        if label.startswith("8") and code == "0":
            out = f"{W}/{'nl' if 'and' in label else 'nl2'}.pto"
            first += f" [{sum(1 for l in open(out) if l.startswith('i '))} i lines for 8 photos]"
        print(f"| {label} | {code} | {secs:.1f} | {mb:.0f} | {first[:200].replace('|', '/')} |", flush=True)


main()
