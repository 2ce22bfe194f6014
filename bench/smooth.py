#!/usr/bin/env python3
"""Photos-only placement on the smooth procedural scene (issue 33): placed count and rotation RMS.

usage: smooth.py [--seeds 1-10] [--orders 1-3] [--bin target/release/spheremosaic] [--sets DIR]
                 [--good] [--extra SET ...]

Each set: `spheremosaic synth SET --grid 0:8 --hfov 70 --width 320 --height 240 --roll-jitter 2
--seed S` (8 photos of the built-in smooth scene), then the photos renamed p###.png in a random
order (numpy default_rng([S, K, 7]) for order K, the truth following, as synth.py --shuffle does)
so that the placement sees them in another order. Each set is aligned from the photos alone
(`align SET -o X.json -q`: no --grid, no --init, no --hfov) and scored against truth.json with
../shared/bench/score.py: photos the automatic placement placed (from its "placed N of M" line),
photos placed after alignment, rotation RMS over all pairs of placed photos (degrees), focal
error, wall seconds. --good adds the `good` set (`synth --grid 0:8 --hfov 70 --width 320
--height 240 --seed 1`, no shuffle). --extra SET aligns an existing set with truth.json too.
Summary: runs with all photos placed and RMS <= 0.01 deg. Needs numpy (the bench venv:
~/.cache/spheremosaic-bench/venv/bin/python).
"""
import argparse, json, os, re, shutil, subprocess, sys, time

HERE = os.path.dirname(os.path.abspath(__file__))
# ../shared beside the checkout (a worktree deeper down finds it further up).
SHARED = next((p for p in (os.path.join(HERE, *[".."] * k, "shared") for k in (2, 3, 4))
               if os.path.isdir(os.path.join(p, "bench"))), os.path.join(HERE, "..", "..", "shared"))
sys.path.insert(0, os.path.join(SHARED, "bench"))
import numpy as np  # noqa: E402
from camio import load_cameras  # noqa: E402
from score import score  # noqa: E402


def seeds(spec):
    out = []
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def make(binary, root, seed, order, roll=2.0):
    """The smooth set of `seed`, shuffled by `order` (0: synth's own names and order)."""
    d = os.path.join(root, "s%d_o%d" % (seed, order) if roll else "good%d" % seed)
    if os.path.exists(os.path.join(d, "truth.json")):
        return d
    tmp = d + ".tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    cmd = [binary, "synth", tmp, "--grid", "0:8", "--hfov", "70", "--width", "320",
           "--height", "240", "--seed", str(seed)]
    if roll:
        cmd += ["--roll-jitter", str(roll)]
    subprocess.run(cmd, check=True, capture_output=True)
    if order:
        truth_path = os.path.join(tmp, "truth.json")
        truth = json.load(open(truth_path))
        names = [im["name"] for im in truth["images"]]
        perm = np.random.default_rng([seed, order, 7]).permutation(len(names))
        new = {old: "p%03d.png" % k for k, old in zip(perm, names)}
        for old in names:
            os.rename(os.path.join(tmp, old), os.path.join(tmp, "x_" + new[old]))
        for old in names:
            os.rename(os.path.join(tmp, "x_" + new[old]), os.path.join(tmp, new[old]))
        for im in truth["images"]:
            im["name"] = new[im["name"]]
        json.dump(truth, open(truth_path, "w"), indent=1)
        os.remove(os.path.join(tmp, "init.json"))  # its names are the old ones; not used
    os.rename(tmp, d)
    return d


def run(binary, d, out):
    imgs = sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith((".png", ".jpg", ".JPG")))
    t = time.time()
    r = subprocess.run([binary, "align", *imgs, "-o", out, "-q"], capture_output=True, text=True)
    secs = time.time() - t
    m = re.search(r"placed (\d+) of (\d+) photos", r.stdout + r.stderr)
    row = {"set": os.path.basename(d), "auto": int(m.group(1)) if m else 0, "s": secs}
    if r.returncode != 0 or not os.path.exists(out):
        row.update(n=len(imgs), placed=0, rms=float("inf"), f_pct=float("nan"), status="error",
                   note=(r.stderr.strip().splitlines() or [""])[-1][:100])
        return row
    s, _ = score(load_cameras(os.path.join(d, "truth.json")), load_cameras(out))
    est = json.load(open(out))
    rms = s["rot_err_deg"]["all_pairs"]
    row.update(n=s["n_truth"], placed=s["n_matched"], rms=rms["rms"] if rms else float("inf"),
               f_pct=100 * (s["focal_rel_err"] or float("nan")),
               status=est.get("verdict", {}).get("status", "?"), note="")
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--orders", default="1-3")
    ap.add_argument("--bin", default=os.path.join(HERE, "..", "target", "release", "spheremosaic"))
    ap.add_argument("--sets", default="/tmp/smooth-sets")
    ap.add_argument("--out", help="keep each run's cameras.json in this folder")
    ap.add_argument("--good", action="store_true", help="also the good set (seed 1, no roll jitter)")
    ap.add_argument("--extra", nargs="*", default=[], help="more sets with truth.json")
    a = ap.parse_args()
    os.makedirs(a.sets, exist_ok=True)
    out_dir = a.out or os.path.join(a.sets, "out")
    os.makedirs(out_dir, exist_ok=True)
    tag = os.path.basename(a.bin)
    dirs = [make(a.bin, a.sets, s, k) for s in seeds(a.seeds) for k in seeds(a.orders)] if a.seeds else []
    if a.good:
        dirs.append(make(a.bin, a.sets, 1, 0, roll=0.0))
    dirs += a.extra
    rows = []
    print("%-12s %5s %7s %10s %9s %9s %6s" % ("set", "auto", "placed", "rms_deg", "f_%", "verdict", "s"))
    for d in dirs:
        r = run(a.bin, d, os.path.join(out_dir, "%s_%s.json" % (os.path.basename(d.rstrip("/")), tag)))
        rows.append(r)
        print("%-12s %3d/%d %5d/%d %10.5f %9.4f %9s %6.2f %s" % (
            r["set"], r["auto"], r["n"], r["placed"], r["n"], r["rms"], r["f_pct"], r["status"],
            r["s"], r["note"]), flush=True)
    ok = sum(r["placed"] == r["n"] and r["rms"] <= 0.01 for r in rows)
    auto = sum(r["auto"] == r["n"] for r in rows)
    print("all placed at <= 0.01 deg: %d of %d; all placed by the automatic placement: %d of %d; "
          "total %.1f s" % (ok, len(rows), auto, len(rows), sum(r["s"] for r in rows)))


if __name__ == "__main__":
    main()
