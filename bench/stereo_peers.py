"""OpenCV StereoSGBM as the matcher peer: the settings of shared/design/peer-numbers.md (block 5,
P1 8·3·25, P2 32·3·25, uniqueness 10, speckle 100/2, 2 threads), timed (median of --repeat after
one warm-up) and scored like superdense scores its own matcher: on valid GT, the raw (valid-only)
map and the map filled by the KITTI devkit's background interpolation."""
import argparse
import statistics
import time

import cv2
import numpy as np
from PIL import Image

cv2.setNumThreads(2)


def background_fill(d):
    """KITTI devkit interpolateBackground: runs along rows take the smaller neighbour, then
    rows and columns are extrapolated to the borders."""
    d = d.copy()
    h, w = d.shape
    for v in range(h):
        row = d[v]
        valid = np.flatnonzero(np.isfinite(row))
        if valid.size == 0:
            continue
        for a, b in zip(valid[:-1], valid[1:]):
            if b - a > 1:
                row[a + 1:b] = min(row[a], row[b])
        row[:valid[0]] = row[valid[0]]
        row[valid[-1] + 1:] = row[valid[-1]]
    for u in range(w):
        col = d[:, u]
        valid = np.flatnonzero(np.isfinite(col))
        if valid.size == 0:
            continue
        col[:valid[0]] = col[valid[0]]
        col[valid[-1] + 1:] = col[valid[-1]]
    return d


def score(d, gt):
    m = np.isfinite(gt) & np.isfinite(d)
    e = np.abs(d[m] - gt[m])
    return e.mean(), 100.0 * (e > 3).mean(), m.sum() / np.isfinite(gt).sum()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--left", required=True)
    ap.add_argument("--right", required=True)
    ap.add_argument("--gt", required=True, help=".npz (inf invalid) or KITTI uint16 .png")
    ap.add_argument("--ndisp", type=int, required=True)
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--scale", type=float, default=1.0,
                    help="resize both images (bilinear) and the GT (nearest, values scaled), as "
                         "superdense --scale does")
    a = ap.parse_args()
    left = cv2.imread(a.left, cv2.IMREAD_COLOR)
    right = cv2.imread(a.right, cv2.IMREAD_COLOR)
    size = (round(left.shape[1] * a.scale), round(left.shape[0] * a.scale))
    if a.scale != 1.0:
        left = cv2.resize(left, size, interpolation=cv2.INTER_LINEAR)
        right = cv2.resize(right, size, interpolation=cv2.INTER_LINEAR)
    if a.gt.endswith(".npz"):
        gt = np.load(a.gt)["arr_0"].astype(np.float64)
        gt[~np.isfinite(gt)] = np.nan
    else:
        raw = np.array(Image.open(a.gt)).astype(np.float64)
        gt = np.where(raw > 0, raw / 256.0, np.nan)
    if a.scale != 1.0:
        gt = cv2.resize(gt, size, interpolation=cv2.INTER_NEAREST) * a.scale
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=a.ndisp, blockSize=5, P1=8 * 3 * 25, P2=32 * 3 * 25,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
    )
    sgbm.compute(left, right)
    ts = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        out = sgbm.compute(left, right)
        ts.append((time.perf_counter() - t) * 1000)
    d = out.astype(np.float64) / 16.0
    d[out < 0] = np.nan
    raw_avg, raw_bad3, cov = score(d, gt)
    filled = background_fill(d)
    avg, bad3, _ = score(filled, gt)
    h, w = gt.shape
    print(f"| OpenCV {cv2.__version__} StereoSGBM | {w}x{h} | {a.ndisp} | {statistics.median(ts):.1f} | {min(ts):.1f} "
          f"| {100 * np.isfinite(d).mean():.1f} | {raw_avg:.3f} / {raw_bad3:.2f} | {avg:.3f} / {bad3:.2f} |")


if __name__ == "__main__":
    main()
