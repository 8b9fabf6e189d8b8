"""How closely a guided output follows its hints: for `superdense run … --guidance gsm --out DIR`
folders, |D_out − GT| binned by the hint's own error |G_exp − GT| (pixels with C > 0.5), and the
histogram of the output's fractional parts (sub-pixel pixel-locking shows as a U shape).

usage: python bench/gsm_floor.py GT.npz RUN [RUN ...]   (GT as in error_by_gradient.py)"""
import sys

import numpy as np

from error_by_gradient import load_gt


def main():
    gt = load_gt(sys.argv[1])
    for d in sys.argv[2:]:
        out = np.load(d + "/output.npy")
        hint = np.load(d + "/expanded.npy")
        conf = np.load(d + "/confidence.npy")
        m = np.isfinite(gt) & np.isfinite(hint) & np.isfinite(out)
        eo, eh = np.abs(out - gt), np.abs(hint - gt)
        print(f"{d}: output {eo[m].mean():.3f} px, hints {eh[m].mean():.3f} px over {m.sum()} px")
        for lo, hi in [(0, 0.1), (0.1, 0.3), (0.3, 1), (1, np.inf)]:
            k = m & (eh >= lo) & (eh < hi) & (conf > 0.5)
            if k.sum():
                print(f"  hint error {lo}-{hi}, C > 0.5: {k.sum():7d} px, output error {eo[k].mean():.3f}")
        frac = out[m] - np.floor(out[m])
        hist = np.histogram(frac, bins=10, range=(0, 1))[0]
        print("  fractional parts, % per tenth:", " ".join(f"{100 * h / m.sum():.0f}" for h in hist))


if __name__ == "__main__":
    main()
