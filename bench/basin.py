#!/usr/bin/env python3
"""Basin of convergence: perturb a set's true cameras by a given rotation (random axis per image)
and focal error, align with spheremosaic, and score against the truth.

usage: basin.py SET_DIR [--rot 2,5,8,10] [--fpct 5,10,15,20] [--seeds 3] [--extra "ALIGN FLAGS"]
                [--bin target/release/spheremosaic]
       basin.py --sets DIR [DIR ...] [--extra "ALIGN FLAGS"]
SET_DIR holds img_###.png and truth.json (as ../shared/bench/synth.py writes them). With --sets,
each DIR's own init.json is the start (synth.py --init-rot-deg R --init-f-pct F --seed S, one
seed per DIR) and one line per DIR is printed: rotation RMS over all pairs, focal error, the photos
reported as not placed, success (RMS below --ok-deg and none unplaced). Needs numpy (run with the
bench venv's python: P=$(../shared/bench/setup.sh | tail -1)).
"""
import argparse, json, math, os, subprocess, sys, tempfile, time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "shared", "bench"))
import numpy as np  # noqa: E402
from camio import axis_angle_R, load_cameras, save_cameras  # noqa: E402
from score import score  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("set_dir", nargs="?")
    ap.add_argument("--sets", nargs="+", help="score each set from its own init.json")
    ap.add_argument("--rot", default="2,5,8,10")
    ap.add_argument("--fpct", default="0,5,10,15,20")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--bin", default=os.path.join(HERE, "..", "target", "release", "spheremosaic"))
    ap.add_argument("--extra", default="", help="more align flags, e.g. '--focal-sweep 0.25'")
    ap.add_argument("--ok-deg", type=float, default=0.02, help="success: rotation RMS below this")
    a = ap.parse_args()
    if a.sets:
        return score_sets(a)
    if not a.set_dir:
        ap.error("give SET_DIR or --sets")
    truth = load_cameras(os.path.join(a.set_dir, "truth.json"))
    tmp = tempfile.mkdtemp()
    print("| init rotation (deg) | init focal (%) | converged | median rot RMS (deg) | median focal err (%) | median time (s) |")
    print("|---|---|---|---|---|---|")
    for rot in [float(x) for x in a.rot.split(",")]:
        for fp in [float(x) for x in a.fpct.split(",")]:
            ok, rms, ferr, secs = 0, [], [], []
            for seed in range(a.seeds):
                rng = np.random.default_rng([seed, int(rot * 10), int(fp * 10)])
                sign = 1 if seed % 2 == 0 else -1
                imgs = [dict(im, R=axis_angle_R(rng.normal(size=3), math.radians(rot)) @ im["R"]) for im in truth["images"]]
                intr = dict(truth["intr"])
                intr["f"] = intr["f"] * (1 + sign * fp / 100)
                init = os.path.join(tmp, "init.json")
                save_cameras(init, intr, imgs, truth["adjacency"])
                out = os.path.join(tmp, "out.json")
                t = time.time()
                r = subprocess.run([a.bin, "align", a.set_dir, "--init", init, "-o", out, "-q"] + a.extra.split(), capture_output=True, text=True)
                secs.append(time.time() - t)
                if r.returncode != 0:
                    rms.append(float("inf"))
                    continue
                s, _ = score(truth, load_cameras(out))
                rms.append(s["rot_err_deg"]["all_pairs"]["rms"])
                ferr.append(100 * s["focal_rel_err"])
                ok += rms[-1] < a.ok_deg
            print("| %.0f | ±%.0f | %d/%d | %.4f | %+.4f | %.1f |" % (
                rot, fp, ok, a.seeds, float(np.median(rms)), float(np.median(ferr)) if ferr else float("nan"),
                float(np.median(secs))), flush=True)


def score_sets(a):
    tmp = tempfile.mkdtemp()
    ok = 0
    for d in a.sets:
        out = os.path.join(tmp, "out.json")
        t = time.time()
        r = subprocess.run([a.bin, "align", d, "--init", os.path.join(d, "init.json"), "-o", out, "-q"]
                           + a.extra.split(), capture_output=True, text=True)
        secs = time.time() - t
        if r.returncode != 0:
            print("%s: failed: %s" % (d, r.stderr.strip()[-200:]), flush=True)
            continue
        with open(out) as fh:
            unplaced = json.load(fh).get("unplaced", [])
        s, _ = score(load_cameras(os.path.join(d, "truth.json")), load_cameras(out))
        rms = s["rot_err_deg"]["all_pairs"]["rms"]
        good = rms <= a.ok_deg and not unplaced
        ok += good
        print("%s: rot RMS %.4f deg, focal %+.4f %%, unplaced %s, %s, %.1f s" % (
            d, rms, 100 * s["focal_rel_err"], unplaced or "none", "ok" if good else "FAIL", secs), flush=True)
    print("converged: %d/%d" % (ok, len(a.sets)))


if __name__ == "__main__":
    main()
