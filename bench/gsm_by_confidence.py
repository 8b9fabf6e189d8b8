"""Where a guided run gains or loses against another on the same pixels: |D_out − GT| of two
`superdense run … --out DIR` folders (e.g. S³ under GSM and the raw signal under GSM), binned by
the first run's confidence C and its hint's own error |G_exp − GT|, with each bin's share of the
difference in Avg; then the bad-3 pixels (|D_out − GT| > 3) of one run and not the other, and how
many of those lie near a depth discontinuity (the GT spans more than 8 px of disparity in the
17×17 window around the pixel) against the share of every pixel that does.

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
    hint_o = np.load(other + "/expanded.npy")
    near = discontinuity(gt)
    bad, bad_o = m & (e > 3), m & (e_o > 3)
    print(f"bad-3: {bad.sum()} px in {run}, {bad_o.sum()} in {other}, {(bad & bad_o).sum()} in both; "
          f"{near[m].mean() * 100:.1f} % of all px are near a discontinuity")
    conf_o = np.load(other + "/confidence.npy")
    for name, k, h, h_o, c in [(run, bad & ~bad_o, hint, hint_o, conf),
                               (other, bad_o & ~bad, hint_o, hint, conf_o)]:
        if k.sum() == 0:
            continue
        print(f"bad only in {name}: {k.sum()} px, {near[k].mean() * 100:.1f} % near a discontinuity, "
              f"median |G_exp − GT| {np.nanmedian(np.abs(h - gt)[k]):.2f} there against "
              f"{np.nanmedian(np.abs(h_o - gt)[k]):.2f} for the other run, "
              f"median C {np.nanmedian(c[k]):.2f}")


def discontinuity(gt, half=8, span=8.0):
    """True where the valid GT inside the (2·half+1)² window spans more than `span`."""
    from numpy.lib.stride_tricks import sliding_window_view as windows

    size = 2 * half + 1
    hi = windows(np.pad(np.where(np.isfinite(gt), gt, -np.inf), half, constant_values=-np.inf),
                 (size, size)).max(axis=(2, 3))
    lo = windows(np.pad(np.where(np.isfinite(gt), gt, np.inf), half, constant_values=np.inf),
                 (size, size)).min(axis=(2, 3))
    return (hi - lo) > span


if __name__ == "__main__":
    main()
