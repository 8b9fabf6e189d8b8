"""Where a guided run gains or loses against another on the same pixels: |D_out − GT| of two
`superdense run … --out DIR` folders (e.g. S³ under GSM and the raw signal under GSM), binned by
the first run's confidence C and its hint's own error |G_exp − GT|, with each bin's share of the
difference in Avg.

usage: python bench/gsm_by_confidence.py GT.npz RUN OTHER_RUN   (GT as in error_by_gradient.py)"""
import sys

import numpy as np

from error_by_gradient import load_gt


def main():
    gt = load_gt(sys.argv[1])
    run, other = sys.argv[2], sys.argv[3]
    out, out_o = np.load(run + "/output.npy"), np.load(other + "/output.npy")
    hint, conf = np.load(run + "/expanded.npy"), np.load(run + "/confidence.npy")
    m = np.isfinite(gt) & np.isfinite(out) & np.isfinite(out_o)
    e, e_o, e_h = np.abs(out - gt), np.abs(out_o - gt), np.abs(hint - gt)
    n = m.sum()
    print(f"all {n} px: {run} {e[m].mean():.3f}, {other} {e_o[m].mean():.3f}")
    hinted = m & np.isfinite(hint)
    for c_lo, c_hi in [(0, 0.1), (0.1, 0.3), (0.3, 0.5), (0.5, 0.8), (0.8, 0.99), (0.99, 1.01)]:
        for h_lo, h_hi in [(0, 0.3), (0.3, 1), (1, 3), (3, np.inf)]:
            k = hinted & (e_h >= h_lo) & (e_h < h_hi) & (conf >= c_lo) & (conf < c_hi)
            if k.sum() > 100:
                print(f"C {c_lo}-{c_hi}, hint error {h_lo}-{h_hi}: {k.sum():7d} px, "
                      f"{e[k].mean():.3f} against {e_o[k].mean():.3f}, "
                      f"share of the Avg difference {(e[k] - e_o[k]).sum() / n:+.4f}")


if __name__ == "__main__":
    main()
