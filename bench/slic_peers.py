"""Times scikit-image and OpenCV ximgproc SLIC with the parameters superdense uses by default:
one segment per 20x20 px, compactness 10, 10 iterations, connectivity enforced. Lab conversion is
inside the timing for both (scikit-image converts internally; superdense does too)."""
import argparse
import statistics
import time

import cv2
import numpy as np
from skimage.io import imread
from skimage.segmentation import slic

cv2.setNumThreads(2)


def timed(fn, repeat):
    fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append((time.perf_counter() - t) * 1000)
    return statistics.median(ts), min(ts), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("images", nargs="+")
    ap.add_argument("--repeat", type=int, default=10)
    a = ap.parse_args()
    print("| peer | image | segments asked | segments got | median ms | min ms |")
    print("|---|---|---|---|---|---|")
    for path in a.images:
        rgb = imread(path)[..., :3]
        h, w = rgb.shape[:2]
        n = w * h // 400

        def sk():
            return slic(rgb, n_segments=n, compactness=10, max_num_iter=10, start_label=0)

        med, lo, labels = timed(sk, a.repeat)
        print(f"| scikit-image slic | {w}x{h} | {n} | {len(np.unique(labels))} | {med:.1f} | {lo:.1f} |")

        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)

        def cv():
            lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2Lab)
            s = cv2.ximgproc.createSuperpixelSLIC(lab, algorithm=cv2.ximgproc.SLIC, region_size=20, ruler=10.0)
            s.iterate(10)
            s.enforceLabelConnectivity()
            return s.getNumberOfSuperpixels()

        med, lo, got = timed(cv, a.repeat)
        print(f"| OpenCV ximgproc SLIC | {w}x{h} | region 20 | {got} | {med:.1f} | {lo:.1f} |")


if __name__ == "__main__":
    main()
