#!/usr/bin/env python3
"""Calibration of the verdict and of the per-photo σ against synthetic sets with truth.

usage: verdict.py [--basin SEEDS] [--handheld SEEDS] [--nosearch SEEDS] [--sets DIR] [--bin target/release/spheremosaic]
                  [--keep DIR [--rejudge]]

--basin 0-19: Jordan Pond 28 × 640×480 (-30:8,0:12,30:8, fov 60) from 10° / ±25 % (synth.py
  --init-rot-deg 10 --init-f-pct 25 --seed S, docs/basin.md), aligned from init.json with
  --search-range 10.
--handheld 0-9: the same panorama, hand-held (synth.py --ypr-jitter 7 --roll-jitter 3
  --gain-sigma 0.1 --vignette 0.2 --noise 2 --radial -0.03 --shuffle S --seed S), aligned from
  the photos alone (automatic placement).
--nosearch 0-4: the basin sets aligned without the search (from 10° / ±25 % they mostly end in a
  wrong minimum: runs the verdict must flag).
Sets are made under --sets (kept between runs). One line per run: true rotation RMS (all pairs,
degrees), photos unplaced, verdict and its reason codes, the photos whose true gauge-aligned error
(the base photo's gauge, as rotation_sigma_deg) is within 3σ; then the summary the issue asks
for: runs above 0.1° that the verdict flags, converged runs (all placed, RMS ≤ 0.1°) it calls
good, photos within 3σ. Needs numpy (the bench venv: P=$(../shared/bench/setup.sh | tail -1)).
"""
import argparse, json, math, os, subprocess, sys, tempfile, time

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared")
sys.path.insert(0, os.path.join(SHARED, "bench"))
import numpy as np  # noqa: E402
from camio import load_cameras, rot_angle_deg  # noqa: E402
from score import score  # noqa: E402

JP = os.path.join(SHARED, "data", "equirect-jordan-pond", "jordan-pond-4096x2048.jpg")
GRID = ["--grid=-30:8,0:12,30:8", "--width", "640", "--height", "480", "--fov", "60"]


def seeds(spec):
    if not spec:
        return []
    out = []
    for part in spec.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def make(kind, seed, root):
    d = os.path.join(root, "%s_%d" % (kind, seed))
    if os.path.exists(os.path.join(d, "truth.json")):
        return d
    extra = (["--init-rot-deg", "10", "--init-f-pct", "25", "--seed", str(seed)] if kind == "basin" else
             ["--ypr-jitter", "7", "--roll-jitter", "3", "--gain-sigma", "0.1", "--vignette", "0.2",
              "--noise", "2", "--radial", "-0.03", "--shuffle", str(seed), "--seed", str(seed)])
    subprocess.run([sys.executable, os.path.join(SHARED, "bench", "synth.py"), JP, d] + GRID + extra,
                   check=True, capture_output=True)
    return d


def sigma_within(truth, est_path):
    """(within 3σ, photos with a σ): true error in the base photo's gauge against σ."""
    est = json.load(open(est_path))
    tn = {im["name"]: im["R"] for im in truth["images"]}
    e = load_cameras(est_path)
    placed = [im for im, raw in zip(e["images"], est["images"]) if raw.get("placed", True) is not False]
    sig = {raw["name"]: raw.get("rotation_sigma_deg") for raw in est["images"]}
    base = [im for im in placed if sig.get(im["name"]) is None]
    if not base:
        return 0, 0
    rb_e, rb_t = base[0]["R"], tn[base[0]["name"]]
    n = ok = 0
    for im in placed:
        s = sig.get(im["name"])
        if s is None:
            continue
        err = rot_angle_deg((im["R"] @ rb_e.T).T @ (tn[im["name"]] @ rb_t.T))
        n += 1
        ok += err <= 3 * s
    return ok, n


def run(a, kind, seed, tmp):
    d = make("basin" if kind == "nosearch" else kind, seed, a.sets)
    out = os.path.join(a.keep or tmp, "%s_%d.json" % (kind, seed))
    cmd = [a.bin, "align", d, "-o", out, "-q"]
    if kind != "handheld":
        cmd += ["--init", os.path.join(d, "init.json")]
    cmd += ["--search-range", "10"] if kind == "basin" else []
    t = time.time()
    if a.rejudge and os.path.exists(out):
        r = subprocess.CompletedProcess(cmd, 0)
    else:
        r = subprocess.run(cmd, capture_output=True, text=True)
    secs = time.time() - t
    if r.returncode != 0:
        return {"run": "%s %d" % (kind, seed), "rms": float("inf"), "unplaced": [], "status": "error",
                "codes": [r.stderr.strip()[-120:]], "within": (0, 0), "s": secs}
    truth = load_cameras(os.path.join(d, "truth.json"))
    est = json.load(open(out))
    s, _ = score(truth, load_cameras(out))
    v = est.get("verdict", {})
    if a.rejudge:
        v = json.loads(subprocess.run([a.bin, "verdict", out], capture_output=True, text=True).stdout)
    return {"run": "%s %d" % (kind, seed), "rms": s["rot_err_deg"]["all_pairs"]["rms"],
            "unplaced": s["unplaced"], "status": v.get("status"),
            "codes": sorted({x["code"] for x in v.get("reasons", [])}),
            "within": sigma_within(truth, out), "s": secs}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--basin", default="0-19")
    ap.add_argument("--handheld", default="0-9")
    ap.add_argument("--nosearch", default="")
    ap.add_argument("--sets", default="/tmp/verdict-sets")
    ap.add_argument("--keep", help="keep each run's cameras.json here")
    ap.add_argument("--rejudge", action="store_true",
                    help="judge the runs kept under --keep again (spheremosaic verdict), aligning only missing ones")
    ap.add_argument("--bin", default=os.path.join(HERE, "..", "target", "release", "spheremosaic"))
    a = ap.parse_args()
    os.makedirs(a.sets, exist_ok=True)
    if a.keep:
        os.makedirs(a.keep, exist_ok=True)
    tmp = tempfile.mkdtemp()
    rows = []
    print("| run | true rot RMS (°) | unplaced | verdict | reasons | within 3σ | time (s) |")
    print("|---|---|---|---|---|---|---|")
    for kind, spec in (("basin", a.basin), ("handheld", a.handheld), ("nosearch", a.nosearch)):
        for seed in seeds(spec):
            r = run(a, kind, seed, tmp)
            rows.append(r)
            print("| %s | %.4f | %s | %s | %s | %d/%d | %.1f |" % (
                r["run"], r["rms"], len(r["unplaced"]), r["status"], ", ".join(r["codes"]) or "—",
                r["within"][0], r["within"][1], r["s"]), flush=True)
    bad = [r for r in rows if r["rms"] > 0.1 or r["unplaced"]]
    conv = [r for r in rows if r not in bad]
    flagged = sum(r["status"] != "good" for r in bad)
    good = sum(r["status"] == "good" for r in conv)
    w3 = sum(r["within"][0] for r in rows)
    wn = sum(r["within"][1] for r in rows)
    print()
    print("runs above 0.1° (or with photos left out) flagged: %d/%d; converged runs called good: %d/%d "
          "(%.0f %%); photos within 3σ: %d/%d (%.1f %%)" % (
              flagged, len(bad), good, len(conv), 100.0 * good / max(1, len(conv)), w3, wn,
              100.0 * w3 / max(1, wn)))


if __name__ == "__main__":
    main()
