"""GDC peer: graph-based depth correction (Pseudo-LiDAR++, Eq. 8-9) in numpy/scipy, run on the
same input as `superdense run --expansion none --guidance gdc`.

This is our own Python re-implementation of the steps the official `gdc/gdc.py`
(mileyan/Pseudo_Lidar_V2) takes, with its library choices (a k-d tree for the kNN graph, a
batched np.linalg.solve of the (k+2)x(k+2) KKT system per point for W, scipy.sparse blocks and
scipy's cg on the normal equations, rtol 5e-4, started from the prediction). The official code
itself is not vendored here. The official code stops on neighbourhoods whose depths are all equal
(a singular KKT system); this peer gives them uniform weights, as superdense does.

usage: python gdc_peer.py RUN_DIR FOCAL CX CY BASELINE DOFFS [REPEAT]
  RUN_DIR holds base.npy (disparity D), expanded.npy (the raw signal, disparity) and output.npy
  (superdense's GDC result) from `superdense run --expansion none --guidance gdc --out RUN_DIR`.
Prints the peer's time and how far its result is from superdense's.
"""

import sys
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, cg
from scipy.spatial import cKDTree

K = 10
W_TOL = 1e-5
RTOL = 5e-4
GATE_M = 2.0
ZMIN, ZMAX = 1.0, 80.0


def gdc(depth, hint, f, cx, cy):
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    valid = np.isfinite(depth) & (depth > ZMIN) & (depth < ZMAX)
    has_hint = np.isfinite(hint) & valid
    has_hint &= np.abs(np.where(has_hint, hint, 0) - np.where(valid, depth, 0)) < GATE_M
    free = valid & ~has_hint
    order = np.concatenate([np.flatnonzero(free), np.flatnonzero(has_hint)])
    n_free = int(free.sum())
    z = depth.ravel()[order]
    pts = np.stack([(u.ravel()[order] - cx) * z / f, (v.ravel()[order] - cy) * z / f, z], axis=1)
    _, nbr = cKDTree(pts).query(pts, k=K + 1, workers=2)
    nbr = nbr[:, 1:]
    zn = z[nbr]
    n = len(z)
    # KKT system of  min ||w||^2  s.t.  w . z_N = z_i,  sum w = 1.
    a = np.zeros((n, K + 2, K + 2))
    a[:, :K, :K] = (1 + W_TOL) * np.eye(K)
    a[:, :K, K] = zn
    a[:, K, :K] = zn
    a[:, :K, K + 1] = 1
    a[:, K + 1, :K] = 1
    rhs = np.zeros((n, K + 2))
    rhs[:, K] = z
    rhs[:, K + 1] = 1
    # The reference stops here when a neighbourhood's depths are all equal (singular system);
    # the peer gives those points uniform weights, as superdense's ridge does, and solves the rest.
    flat = np.ptp(zn, axis=1) < 1e-9
    wts = np.full((n, K), 1.0 / K)
    wts[~flat] = np.linalg.solve(a[~flat], rhs[~flat][..., None])[:, :K, 0]
    W = sp.csr_matrix((wts.ravel(), nbr.ravel(), np.arange(0, n * K + 1, K)), shape=(n, n))
    W_ff, W_fl = W[:n_free, :n_free], W[:n_free, n_free:]
    W_lf, W_ll = W[n_free:, :n_free], W[n_free:, n_free:]
    g = hint.ravel()[order][n_free:]
    A = sp.vstack([sp.identity(n_free) - W_ff, W_lf]).tocsr()
    b = np.concatenate([W_fl @ g, g - W_ll @ g])
    At = A.T.tocsr()
    op = LinearOperator((n_free, n_free), matvec=lambda x: At @ (A @ x), dtype=np.float64)
    x, info = cg(op, At @ b, x0=z[:n_free], rtol=RTOL)
    out = depth.copy().ravel()
    out[order[:n_free]] = x
    hv = np.isfinite(hint.ravel())
    out[hv] = hint.ravel()[hv]
    return out.reshape(h, w), n, info


def main():
    d = sys.argv[1]
    f, cx, cy, base, doffs = map(float, sys.argv[2:7])
    repeat = int(sys.argv[7]) if len(sys.argv) > 7 else 3
    disp = np.load(f"{d}/base.npy").astype(np.float64)
    hint_d = np.load(f"{d}/expanded.npy").astype(np.float64)
    ours = np.load(f"{d}/output.npy").astype(np.float64)
    to_depth = lambda x: np.where(x + doffs > 0, f * base / (x + doffs), np.nan)
    depth, hint = to_depth(disp), to_depth(hint_d)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out, n, info = gdc(depth, hint, f, cx, cy)
        times.append(time.perf_counter() - t)
    out_d = f * base / out - doffs
    both = np.isfinite(out_d) & np.isfinite(ours)
    diff = np.abs(out_d - ours)[both]
    print(f"peer gdc (numpy/scipy): {n} points, cg info {info}, median {1000 * np.median(times):.0f} ms "
          f"(min {1000 * min(times):.0f}) over {repeat}")
    print(f"|peer - superdense| disparity: mean {diff.mean():.4f} px, p99 {np.percentile(diff, 99):.4f} px, "
          f"max {diff.max():.4f} px over {both.sum()} pixels")


if __name__ == "__main__":
    main()
