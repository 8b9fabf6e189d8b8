"""Per-patch inference time of S3 ONNX models on onnxruntime (the peer of `superdense bench
--what s3`), on the same input shape: 4 batches of B patches, 2 intra-op threads, median of R runs.

usage: s3_ort_bench.py MODEL.onnx [MODEL.onnx ...] [--batch 512] [--repeat 10] [--threads 2]
"""
import argparse
import time

import numpy as np
import onnx
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("models", nargs="+")
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    print("| model | P | batch | threads | ms per patch (median) | min |")
    print("|---|---|---|---|---|---|")
    for path in a.models:
        meta = {p.key: p.value for p in onnx.load(path).metadata_props}
        p = int(meta["superdense.patch"])
        c = len(meta["superdense.channels"].split(","))
        so = ort.SessionOptions()
        so.intra_op_num_threads = a.threads
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        rng = np.random.default_rng(0)
        xs = [rng.standard_normal((a.batch, c, p, p), dtype=np.float32) for _ in range(4)]
        for x in xs:
            sess.run(["confidence"], {"patches": x})
        ts = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            for x in xs:
                sess.run(["confidence"], {"patches": x})
            ts.append((time.perf_counter() - t) * 1000 / (4 * a.batch))
        ts.sort()
        print(f"| {path} | {p} | {a.batch} | {a.threads} | {ts[len(ts) // 2]:.4f} | {ts[0]:.4f} |")


if __name__ == "__main__":
    main()
