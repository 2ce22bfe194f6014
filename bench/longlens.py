#!/usr/bin/env python3
"""The long-lens partial pan of issue 33, N seeds: ours (photos only) against OpenCV's detail pipeline.

Two rows of 10 photos at 11° steps with a 25° lens, hand-held ±2°, shuffled (`synth.py … --fov 25
--grid "0:10:0:11,10:10:0:11" --ypr-jitter 2 --shuffle S --seed S` on Jordan Pond). Each set is
rendered once into WORK/sN and kept; OpenCV's cameras are kept in WORK/sN.cv.json (computed once,
~25 s a set); ours are aligned afresh by BIN from the photos alone (`align p*.png`, plus any
arguments after `--`). Prints one row per seed: the gauge-invariant rotation RMS over all pairs
(`score.py`), the focal length's error, our σ of f, the verdict and its reasons' codes.

usage: bench/longlens.py BIN [--seeds 1-10] [--work /tmp/longlens] [--no-opencv] [--grid G]
                         [--fov 25] [--set-args "..."] [-- ALIGN_ARGS...]
(run from the project's root, with the bench venv's python: ~/.cache/spheremosaic-bench/venv/bin/python)
"""
import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.normpath(os.path.join(HERE, "..", "..", "shared"))
if not os.path.isdir(SHARED):
    SHARED = "/work/shared"
BENCH = os.path.join(SHARED, "bench")
EQUIRECT = os.path.join(SHARED, "data", "equirect-jordan-pond", "jordan-pond-4096x2048.jpg")


def seeds_of(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def score(truth, est):
    r = subprocess.run([sys.executable, os.path.join(BENCH, "score.py"), truth, est],
                       capture_output=True, text=True, check=True)
    d = json.loads(r.stdout)
    return d["rot_err_deg"]["all_pairs"]["rms"], d["focal_rel_err"], len(d.get("missing", []))


def main():
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("bin")
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--work", default="/tmp/longlens")
    ap.add_argument("--no-opencv", action="store_true")
    ap.add_argument("--grid", default="0:10:0:11,10:10:0:11")
    ap.add_argument("--fov", default="25")
    ap.add_argument("--set-args", default="--ypr-jitter 2",
                    help="more synth.py arguments (the set's name includes none of them: give "
                         "another --work for other sets)")
    a = ap.parse_args(argv)
    os.makedirs(a.work, exist_ok=True)
    print(f"# {a.bin} {' '.join(extra)}")
    print("| seed | ours RMS (°) | ours f err (%) | σ_f (%) | floor σ_f (%) | f spread (°) | verdict | reasons | OpenCV RMS (°) | OpenCV f err (%) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s in seeds_of(a.seeds):
        d = os.path.join(a.work, f"s{s}")
        if not os.path.exists(os.path.join(d, "truth.json")):
            subprocess.run([sys.executable, os.path.join(BENCH, "synth.py"), EQUIRECT, d,
                            "--fov", a.fov, "--grid", a.grid, "--shuffle", str(s), "--seed", str(s),
                            *a.set_args.split()],
                           check=True, capture_output=True)
        truth = os.path.join(d, "truth.json")
        photos = sorted(os.path.join(d, n) for n in os.listdir(d) if n.endswith(".png"))
        ours = os.path.join(a.work, f"s{s}.ours.json")
        r = subprocess.run(["nice", a.bin, "align", *photos, "-o", ours, "-q", *extra],
                           capture_output=True, text=True)
        if r.returncode not in (0, 3) or not os.path.exists(ours):
            print(f"| {s} | failed: {r.stderr.strip()[-200:]} |")
            continue
        rms, ferr, missing = score(truth, ours)
        cams = json.load(open(ours))
        sf = cams.get("focal_sigma_px")
        sf_pct = f"{100 * sf / cams['intrinsics']['f']:.4f}" if sf else "—"
        fl = cams.get("focal_floor_sigma_px")
        fl_pct = f"{100 * fl / cams['intrinsics']['f']:.3f}" if fl else "—"
        spread = cams.get("focal_spread_deg")
        spread = f"{spread:.3f}" if spread is not None else "—"
        v = cams.get("verdict", {})
        codes = ",".join(sorted({x.get("code", "?") for x in v.get("reasons", [])})) or "—"
        cv = "—", "—"
        if not a.no_opencv:
            cvj = os.path.join(a.work, f"s{s}.cv.json")
            if not os.path.exists(cvj):
                subprocess.run(["nice", sys.executable, os.path.join(BENCH, "peers", "opencv_detail.py"),
                                d, cvj], capture_output=True)
            if os.path.exists(cvj):
                c = score(truth, cvj)
                cv = f"{c[0]:.4f}" + (f" ({c[2]} missing)" if c[2] else ""), f"{100 * c[1]:+.4f}"
        miss = f" ({missing} missing)" if missing else ""
        print(f"| {s} | {rms:.4f}{miss} | {100 * ferr:+.4f} | {sf_pct} | {fl_pct} | {spread} | {v.get('status', '?')} | "
              f"{codes} | {cv[0]} | {cv[1]} |", flush=True)


if __name__ == "__main__":
    main()
