#!/usr/bin/env python3
"""Each placed photo's best pair against its true error: the evidence for the threshold at which
the aligner leaves out a photo that lines up with no neighbour (align::mismatched_photos, the
verdict's photo-mismatch test; docs/accuracy.md, "A photo that lines up with no neighbour").

usage: mismatch.py CAMERAS.json[:TRUTH.json] ... [--rows N]

For every placed photo of every cameras.json (as `spheremosaic align` writes it, with
"pair_stats"): its best pair's nssd, the best tiles' nssd of its pairs, the set's typical best
(median over the photos), the ratio best / typical, and, with a truth, its error in degrees (the
median over the other placed photos of the pair rotation error: one wrong photo does not move the
others' figure). Prints the rows with the highest ratio, then the largest figures of the photos
within 0.05° of the truth, of the photos without a truth, and the photos beyond 0.05°.
Needs numpy (the bench venv: P=$(../shared/bench/setup.sh | tail -1)).
"""
import argparse, json, os, sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "shared", "bench"))
import numpy as np  # noqa: E402
from camio import load_cameras, rot_angle_deg  # noqa: E402


def photo_errors(est_path, truth_path):
    t, e = load_cameras(truth_path), load_cameras(est_path)
    tb = {im["name"]: im for im in t["images"]}
    eb = {im["name"]: im for im in e["images"] if im.get("placed", True) is not False}
    names = [n for n in eb if n in tb]
    err = {}
    for a in names:
        errs = [rot_angle_deg((eb[b]["R"] @ eb[a]["R"].T).T @ (tb[b]["R"] @ tb[a]["R"].T))
                for b in names if b != a]
        err[a] = float(np.median(errs)) if errs else float("nan")
    return err


def rows_of(est_path, truth_path):
    raw = json.load(open(est_path))
    n = len(raw["images"])
    best, tiles = [np.inf] * n, [np.inf] * n
    for p in raw.get("pair_stats", []):
        if p.get("nssd") is None:
            continue
        for i in p["pair"]:
            best[i] = min(best[i], p["nssd"])
            tiles[i] = min(tiles[i], p.get("nssd_best_tiles") or np.inf)
    finite = sorted(b for b in best if np.isfinite(b))
    typical = finite[len(finite) // 2] if finite else float("nan")
    err = photo_errors(est_path, truth_path) if truth_path else {}
    label = os.path.basename(os.path.dirname(os.path.abspath(est_path))) + "/" + os.path.basename(est_path)
    for i, im in enumerate(raw["images"]):
        if im.get("placed", True) is False or not np.isfinite(best[i]):
            continue
        yield (label, im["name"], best[i], tiles[i], typical, best[i] / typical,
               err.get(im["name"], float("nan")))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sets", nargs="+")
    ap.add_argument("--rows", type=int, default=20)
    a = ap.parse_args()
    rows = []
    for s in a.sets:
        est, _, truth = s.partition(":")
        rows.extend(rows_of(est, truth or None))
    rows.sort(key=lambda r: -r[5])
    print("set photo best tiles typical ratio err_deg")
    for r in rows[: a.rows]:
        print("%s %s %.3f %.3f %.3f %.1f %.4f" % r)
    groups = {
        "within 0.05° of the truth": [r for r in rows if r[6] <= 0.05],
        "no truth": [r for r in rows if np.isnan(r[6])],
        "beyond 0.05°": [r for r in rows if r[6] > 0.05],
    }
    for name, g in groups.items():
        if g:
            print("%s: %d photos, best ≤ %.3f, ratio ≤ %.1f, tiles ≤ %.3f" % (
                name, len(g), max(r[2] for r in g), max(r[5] for r in g), max(r[3] for r in g)))


if __name__ == "__main__":
    main()
