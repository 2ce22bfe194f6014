"""ghostdiag.py STATIC.png MOVERS.png: the ghosts.py fraction split into the rim of solid movers (within
one pixel of an alpha >= 0.85 pixel) and the rest (a ghost away from any solid mover)."""
import sys, numpy as np, cv2
from PIL import Image
a = np.asarray(Image.open(sys.argv[1]).convert("RGB"), np.float64)
b = np.asarray(Image.open(sys.argv[2]).convert("RGB"), np.float64)
M = np.array([255.0, 0.0, 255.0]) - a; D = b - a
mm = (M * M).sum(-1)
ok = (mm > 80.0 ** 2) & (np.sqrt((D * D).sum(-1)) > 12)
alpha = np.zeros(mm.shape); alpha[ok] = (D * M).sum(-1)[ok] / mm[ok]
g = ok & (alpha > 0.15) & (alpha < 0.85)
solid = (alpha >= 0.85).astype(np.uint8)
near = cv2.dilate(solid, np.ones((3, 3), np.uint8)) > 0
far = g & ~near
print("ghost %.3f  rim %.3f  away-from-solid %.4f (%d px)" % (g.sum()/ok.sum(), (g&near).sum()/ok.sum(), far.sum()/ok.sum(), far.sum()))
if len(sys.argv) > 3:
    ys, xs = np.nonzero(far)
    print("far px sample:", list(zip(xs[:10], ys[:10])))
