"""Where an expansion errs: |G_exp − GT| of two `superdense run` outputs, binned by the GT's local
disparity gradient (px of disparity per px) and by the GT disparity.

usage: python bench/error_by_gradient.py GT.png|GT.npz RUN_A RUN_B
  GT: a KITTI 16-bit PNG (value / 256, 0 = none) or an .npz/.npy disparity map (NaN/≤0 = none);
  RUN_A, RUN_B: `superdense run … --guidance none --no-stereo --out DIR` folders (expanded.npy).
The gradient is a central difference over ±1…±4 px, the smallest span where both ends have GT
(KITTI's LiDAR GT has gaps between rows, so many pixels get none and are left out of the bins)."""
import sys

import numpy as np


def load_gt(path):
    if path.endswith(".png"):
        from PIL import Image

        gt = np.array(Image.open(path)).astype(np.float32) / 256.0
    else:
        z = np.load(path)
        gt = (z[z.files[0]] if hasattr(z, "files") else z).astype(np.float32)
    gt[~np.isfinite(gt) | (gt <= 0)] = np.nan
    return gt


def gradient(gt, axis):
    g = np.full_like(gt, np.nan)
    for k in (4, 3, 2, 1):
        a = np.full_like(gt, np.nan)
        if axis == 0:
            a[k:-k] = (gt[2 * k:] - gt[:-2 * k]) / (2 * k)
        else:
            a[:, k:-k] = (gt[:, 2 * k:] - gt[:, :-2 * k]) / (2 * k)
        g = np.where(np.isfinite(a), a, g)
    return g


def main():
    gt = load_gt(sys.argv[1])
    a_dir, b_dir = sys.argv[2], sys.argv[3]
    a = np.load(a_dir + "/expanded.npy")
    b = np.load(b_dir + "/expanded.npy")
    valid = np.isfinite(a) & np.isfinite(b) & np.isfinite(gt)
    ea, eb = np.abs(a - gt), np.abs(b - gt)
    print(f"all {valid.sum()} px: A {ea[valid].mean():.3f}  B {eb[valid].mean():.3f}  (A = {a_dir}, B = {b_dir})")
    g = np.hypot(gradient(gt, 0), gradient(gt, 1))
    print("by |grad GT| (px/px):")
    for lo, hi in [(0, 0.05), (0.05, 0.1), (0.1, 0.2), (0.2, 0.3), (0.3, 0.5), (0.5, 1), (1, np.inf)]:
        m = valid & (g >= lo) & (g < hi)
        if m.sum():
            print(f"  {lo}-{hi}: {m.sum():7d} px  A {ea[m].mean():.3f}  B {eb[m].mean():.3f}")
    print("by GT disparity (px):")
    for lo, hi in [(0, 10), (10, 20), (20, 30), (30, 40), (40, 50), (50, np.inf)]:
        m = valid & (gt >= lo) & (gt < hi)
        if m.sum():
            print(f"  {lo}-{hi}: {m.sum():7d} px  A {ea[m].mean():.3f}  B {eb[m].mean():.3f}")


if __name__ == "__main__":
    main()
