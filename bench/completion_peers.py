#!/usr/bin/env python3
"""Times the depth-completion peers on one sparse input (a `superdense run --expansion none`
expanded.npy, NaN = no point; depth, or disparity turned into depth with --fb):

- IP-Basic (../shared/tools/ipbasic_peer.py, numpy + OpenCV): fill_in_fast (bilateral), and
  fill_in_multiscale (bilateral);
- OpenCV distanceTransformWithLabels (DIST_L2, mask 5 — a 5×5 chamfer approximation of the
  Euclidean distance, not exact — DIST_LABEL_PIXEL): the nearest-point fill.

Prints one Markdown row per peer: median, min and max ms of --repeat runs after one warm-up.
"""

import argparse
import importlib.util
import time

import cv2
import numpy as np


def timed(f, repeat):
    f()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        ts.append((time.perf_counter() - t) * 1000.0)
    ts.sort()
    return ts[len(ts) // 2], ts[0], ts[-1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sparse", required=True)
    ap.add_argument("--peer", required=True)
    ap.add_argument("--fb", type=float, help="f·B: the input is disparity, depth = fb / d")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    cv2.setNumThreads(a.threads)
    spec = importlib.util.spec_from_file_location("ipbasic_peer", a.peer)
    peer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(peer)
    s = np.load(a.sparse).astype(np.float64)
    if a.fb:
        s = np.where(np.isfinite(s) & (s > 0), a.fb / s, np.nan)
    inp = np.where(np.isfinite(s), s, 0.0).astype(np.float32)
    h, w = inp.shape
    n = int((inp > 0).sum())
    mask = np.where(inp > 0, 0, 255).astype(np.uint8)
    rows = [
        ("IP-Basic peer fill_in_fast (bilateral)",
         lambda: peer.fill_fast(inp.copy(), extrapolate=False, blur="bilateral")),
        ("IP-Basic peer fill_in_multiscale (bilateral)",
         lambda: peer.fill_multiscale(inp.copy(), extrapolate=False, blur="bilateral")),
        ("OpenCV distanceTransformWithLabels (L2, mask 5)",
         lambda: cv2.distanceTransformWithLabels(mask, cv2.DIST_L2, 5,
                                                 labelType=cv2.DIST_LABEL_PIXEL)),
    ]
    for name, f in rows:
        med, lo, hi = timed(f, a.repeat)
        print(f"| {name} | {w}x{h} | {n} | {a.threads} | {med:.2f} | {lo:.2f} | {hi:.2f} |")


if __name__ == "__main__":
    main()
