"""Runs an S3 ONNX model with onnxruntime (an ONNX reader independent of tract) and compares
its output with the expected one.

usage: onnx_parity.py MODEL.onnx INPUT.npy EXPECTED.npy [--points POINTS.npy] [--tol 1e-4]
INPUT is `patches` (contract 1) or, with --points, `image` (contract 2, `points` from POINTS).
Prints max_abs_diff and the model's metadata; exits 1 when the difference is over --tol.
"""
import argparse
import sys

import numpy as np
import onnx
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("input")
    ap.add_argument("expected")
    ap.add_argument("--points")
    ap.add_argument("--tol", type=float, default=1e-4)
    a = ap.parse_args()
    m = onnx.load(a.model)
    onnx.checker.check_model(m)
    meta = {p.key: p.value for p in m.metadata_props}
    sess = ort.InferenceSession(a.model, providers=["CPUExecutionProvider"])
    x = np.load(a.input).astype(np.float32)
    if a.points:
        feeds = {"image": x, "points": np.load(a.points).astype(np.float32)}
    else:
        feeds = {"patches": x}
    (y,) = sess.run(["confidence"], feeds)
    want = np.load(a.expected)
    diff = float(np.max(np.abs(y - want)))
    print(f"max_abs_diff {diff:.3e} over {y.size} values (onnxruntime {ort.__version__})")
    for k in sorted(meta):
        print(f"  {k} = {meta[k]}")
    return 0 if diff < a.tol else 1


if __name__ == "__main__":
    sys.exit(main())
