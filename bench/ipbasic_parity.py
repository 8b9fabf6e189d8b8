#!/usr/bin/env python3
"""superdense's `ipbasic` against the independent IP-Basic peer (numpy + OpenCV), pixel by pixel.

For every case (a scene, a sparse signal) and every variant (fast / multiscale, bilateral /
gaussian, with and without extrapolation) this runs `superdense run` twice — `--expansion none`
(the sparse signal as superdense draws it) and `--expansion ipbasic` — hands the same sparse
depth to the peer's `fill_fast` / `fill_multiscale`, and compares the two fills in depth (m) on
the pixels both fill: the share within 1 mm, the largest |Δ|, and the pixels only one fills.
Disparity scenes are given with --focal/--baseline, so both sides see depth = f·B / d.

With --fixture OUT.npz it also writes the sparse input and the peer's fills of one case (the
unit test's fixture, tests/ipbasic.rs); --crop W,H crops the scene first (from the top-left).

Usage: bench/ipbasic_parity.py --bin target/debug/superdense --peer ../shared/tools/ipbasic_peer.py
       [--data ../shared/data] [--json out.json]
"""

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

VARIANTS = [
    ("fast", "bilateral", False),
    ("fast", "gaussian", False),
    ("fast", "bilateral", True),
    ("fast", "gaussian", True),
    ("multiscale", "bilateral", False),
    ("multiscale", "gaussian", False),
    ("multiscale", "bilateral", True),
    ("multiscale", "gaussian", True),
]


def cases(data):
    k15 = os.path.join(data, "kitti2015_000046")
    k15_args = [k15, "--focal", "721.54", "--baseline", "0.5327"]
    fb15 = 721.54 * 0.5327
    obj = os.path.join(data, "kitti_object_000000")
    obj_args = ["--left", os.path.join(obj, "image_2_000000.png"),
                "--lidar", os.path.join(obj, "velodyne_000000.bin"),
                "--calib", os.path.join(obj, "calib_000000.txt")]
    mono = os.path.join(data, "kitti_completed_depth", "mono", "000001")
    mono_args = ["--left", os.path.join(mono, "image.png"), "--gt", os.path.join(mono, "gt_depth.png"),
                 "--gt-kind", "depth"]
    return [
        ("KITTI 2015 000046, uniform 15 %", k15_args + ["--sample", "uniform:0.15"], fb15),
        ("KITTI 2015 000046, uniform 2 %", k15_args + ["--sample", "uniform:0.02"], fb15),
        ("KITTI 2015 000046, lines:64", k15_args + ["--sample", "lines:64"], fb15),
        ("KITTI object 000000, Velodyne", obj_args, None),
        ("KITTI completed depth mono 000001, uniform 2 %", mono_args + ["--sample", "uniform:0.02"], None),
    ]


def load_peer(path):
    spec = importlib.util.spec_from_file_location("ipbasic_peer", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(binary, args, extra, out):
    cmd = [binary, "run", *args, "--guidance", "none", "--out", out, *extra]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return np.load(os.path.join(out, "expanded.npy")).astype(np.float64)


def to_depth(m, fb):
    if fb is None:
        return m
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(m) & (m > 0), fb / m, np.nan)


def flags(fill, blur, extra):
    f = ["--expansion", "ipbasic", "--ipbasic-fill", fill, "--ipbasic-blur", blur]
    return f + (["--ipbasic-extrapolate"] if extra else [])


def peer_fill(peer, sparse_depth, fill, blur, extra):
    inp = np.where(np.isfinite(sparse_depth), sparse_depth, 0.0).astype(np.float32)
    f = peer.fill_fast if fill == "fast" else peer.fill_multiscale
    dense = f(inp.copy(), max_depth=100.0, extrapolate=extra, blur=blur)
    return np.where(dense > peer.EMPTY, dense, np.nan).astype(np.float64)


def compare(ours, theirs):
    a, b = np.isfinite(ours), np.isfinite(theirs)
    both = a & b
    d = np.abs(ours[both] - theirs[both])
    return {
        "both": int(both.sum()),
        "within_1mm": float((d <= 1e-3).mean()) if d.size else None,
        "max_abs_m": float(d.max()) if d.size else None,
        "only_ours": int((a & ~b).sum()),
        "only_peer": int((b & ~a).sum()),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", required=True)
    ap.add_argument("--peer", required=True)
    ap.add_argument("--data", default="../shared/data")
    ap.add_argument("--json")
    ap.add_argument("--only", help="the cases whose name contains this")
    ap.add_argument("--fixture", help="write the fixture of the built-in sample here (.npz)")
    a = ap.parse_args()
    peer = load_peer(a.peer)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if a.fixture:
            write_fixture(a, peer, tmp)
            return
        print("| case | variant | pixels both fill | within 1 mm | max |Δ| (m) | only ours | only peer |")
        print("|---|---|---|---|---|---|---|")
        for name, args, fb in cases(a.data):
            if a.only and a.only not in name:
                continue
            sparse = to_depth(run(a.bin, args, ["--expansion", "none"], os.path.join(tmp, "none")), fb)
            for fill, blur, extra in VARIANTS:
                ours = to_depth(run(a.bin, args, flags(fill, blur, extra), os.path.join(tmp, "ip")), fb)
                theirs = peer_fill(peer, sparse, fill, blur, extra)
                c = compare(ours, theirs)
                variant = f"{fill}, {blur}{', extrapolate' if extra else ''}"
                rows.append({"case": name, "variant": variant, **c})
                within = "–" if c["within_1mm"] is None else f"{100 * c['within_1mm']:.4f} %"
                mx = "–" if c["max_abs_m"] is None else f"{c['max_abs_m']:.2e}"
                print(f"| {name} | {variant} | {c['both']} | {within} | {mx} | {c['only_ours']} | {c['only_peer']} |")
                sys.stdout.flush()
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    worst = min((r["within_1mm"] for r in rows if r["within_1mm"] is not None), default=None)
    print(f"\nworst share within 1 mm: {worst}")
    sys.exit(0 if worst is not None and worst >= 0.999 else 1)


def write_fixture(a, peer, tmp):
    """The built-in sample (Motorcycle, in the repository), 15 % of its GT, as depth through its
    calibration, cropped to 320×240: the sparse depth and the peer's fill for every variant."""
    sample = ["--sample", "uniform:0.15"]
    none = run(a.bin, sample, ["--expansion", "none"], os.path.join(tmp, "none"))
    # The sample's calib.txt: f 994.978 px, baseline 193.001 mm, doffs 31.086 px.
    f, b, doffs = 994.978, 0.193001, 31.086
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(np.isfinite(none), f * b / (none + doffs), np.nan)
    depth = depth[:240, :320].astype(np.float32)
    out = {"sparse": np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)}
    for fill, blur, extra in VARIANTS:
        key = f"{fill}_{blur}{'_extrapolate' if extra else ''}"
        out[key] = peer_fill(peer, depth, fill, blur, extra).astype(np.float32)
    np.savez_compressed(a.fixture, **out)
    print(f"wrote {a.fixture}: {', '.join(out)}")


if __name__ == "__main__":
    main()
