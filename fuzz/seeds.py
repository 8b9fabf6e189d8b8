#!/usr/bin/env python3
"""Writes the fuzz seed corpus (fuzz/corpus/<target>/) from the built-in sample.

Every seed comes from the repository's own Middlebury 2014 Motorcycle sample (assets/sample) or
is written here in a format's layout with made-up numbers: no KITTI or NYU file (their terms keep
them in ../shared) is copied. Crops are small so that the fuzzer runs thousands of inputs a second.
Run with bench/.venv's python (numpy, pillow): `bench/.venv/bin/python fuzz/seeds.py`.

The evaluation targets (`eval_json`, `frame_record`) take their seeds from a real evaluation of
the sample, made by the binary and read here (any python 3):

    printf 'id,left,right,gt,calib,scale\nf0,L,R,GT,CALIB,1\nf1,L,R,GT,CALIB,1.2\nbad,/nonexistent.png,,GT,,1\n' > s.csv
      (L, R, GT, CALIB: assets/sample/motorcycle_{left,right}.png, motorcycle_disp.npz, calib.txt)
    superdense eval s.csv --seeds 0 --expansions nearest,ipbasic --guidance none,output --scale 0.06 --out ev
    superdense eval s.csv --seeds 0 --expansions nearest --guidance none --scale 0.06 --shard 1/2 --out ev-shard
    python3 fuzz/seeds.py --eval ev ev-shard
"""
import io
import json
import struct
import zipfile
from pathlib import Path

try:  # the sample-derived seeds need them; `--eval` does not
    import numpy as np
    from PIL import Image
except ImportError:
    np = Image = None

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "assets" / "sample"
OUT = ROOT / "fuzz" / "corpus"


def put(target, name, data):
    d = OUT / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def disparity():
    with np.load(SAMPLE / "motorcycle_disp.npz") as z:
        return z[sorted(z.files)[0]].astype(np.float32)


def pfm(a, little=True):
    h, w = a.shape
    head = b"Pf\n%d %d\n%s\n" % (w, h, b"-1.0" if little else b"1.0")
    rows = np.flipud(a).astype("<f4" if little else ">f4")
    return head + rows.tobytes()


def npy(a):
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def npz(a, compressed):
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, disp=a)
    return buf.getvalue()


def png(img, **kw):
    buf = io.BytesIO()
    img.save(buf, format="PNG", **kw)
    return buf.getvalue()


def jpeg(img, **kw):
    buf = io.BytesIO()
    img.save(buf, format="JPEG", **kw)
    return buf.getvalue()


def main():
    d = disparity()
    crop = d[200:224, 300:332].copy()  # 32x24 across the motorcycle's edge
    crop_nan = crop.copy()
    crop_nan[::5, ::3] = np.inf
    put("pfm", "crop_le.pfm", pfm(crop))
    put("pfm", "crop_be_inf.pfm", pfm(crop_nan, little=False))
    put("pfm", "colour.pfm", b"PF\n2 1\n-1.0\n" + np.arange(6, dtype="<f4").tobytes())
    put("npy", "crop_f4.npy", npy(crop))
    put("npy", "crop_f8.npy", npy(crop_nan.astype(np.float64)))
    put("npy", "fortran.npy", npy(np.asfortranarray(crop[:4, :6])))
    put("npz", "crop.npz", npz(crop, False))
    put("npz", "crop_compressed.npz", npz(crop_nan, True))

    # Maps as PNG: KITTI's uint16 (disparity × 256), 8-bit gray, RGB with equal channels.
    raw16 = np.where(np.isfinite(crop), np.round(crop * 256), 0).astype(np.uint16)
    put("png_map", "kitti16.png", b"\x01" + png(Image.fromarray(raw16)))
    raw8 = np.where(np.isfinite(crop), np.round(crop * 2), 0).astype(np.uint8)
    put("png_map", "gray8.png", b"\x00" + png(Image.fromarray(raw8)))
    put("png_map", "rgb_equal.png", b"\x02" + png(Image.fromarray(np.stack([raw8] * 3, -1))))

    left = Image.open(SAMPLE / "motorcycle_left.png").convert("RGB").crop((300, 200, 348, 232))
    put("image", "left.png", png(left))
    put("image", "left_rgba.png", png(left.convert("RGBA")))
    put("image", "left_gray.png", png(left.convert("L")))
    put("image", "left_interlaced.png", png(left, optimize=False))
    put("image", "left.jpg", jpeg(left, quality=90))
    put("image", "left_progressive.jpg", jpeg(left, quality=75, progressive=True))
    put("image", "left_gray.jpg", jpeg(left.convert("L"), quality=80))

    put("calib", "middlebury.txt", (SAMPLE / "calib.txt").read_bytes())
    put(
        "calib",
        "kitti_object.txt",
        b"P0: 700 0 600 0 0 700 180 0 0 0 1 0\n"
        b"P1: 700 0 600 -380 0 700 180 0 0 0 1 0\n"
        b"P2: 700 0 600 45 0 700 180 0.2 0 0 1 0.003\n"
        b"P3: 700 0 600 -335 0 700 180 2 0 0 1 0.003\n"
        b"R0_rect: 1 0 0 0 1 0 0 0 1\n"
        b"Tr_velo_to_cam: 0 -1 0 0 0 0 -1 -0.08 1 0 0 -0.27\n"
        b"Tr_imu_to_velo: 1 0 0 -0.8 0 1 0 0.3 0 0 1 -0.9\n",
    )
    put(
        "calib",
        "kitti_cam_to_cam.txt",
        b"calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.95e-02\n"
        b"S_rect_02: 1242 375\nP_rect_02: 720 0 610 45 0 720 170 0.2 0 0 1 0.003\n"
        b"S_rect_03: 1242 375\nP_rect_03: 720 0 610 -340 0 720 170 2 0 0 1 0.003\n",
    )
    put("calib", "bare_k.txt", b"720 0 610\n0 720 170\n0 0 1\n")

    rng = np.random.default_rng(0)
    n = 48
    pts = np.stack(
        [rng.uniform(2, 40, n), rng.uniform(-10, 10, n), rng.uniform(-2, 1, n), rng.uniform(0, 1, n)], 1
    ).astype("<f4")
    put("velodyne", "scan.bin", pts.tobytes())
    pts[::7, 0] = np.nan
    put("velodyne", "scan_nan.bin", pts.tobytes())

    for m in ["s3-b4.onnx", "s3-b4-gsm.onnx"]:
        put("onnx", m, (ROOT / "assets" / "models" / m).read_bytes())

    csv = (
        b"id,left,right,gt,gt_scale,gt_kind,focal,baseline,calib,lidar,sparse,max_disp\n"
        b"# a comment\n"
        b"a,a/l.png,a/r.png,a/gt.png,4,,700,0.5,,,,64\n"
        b",b.png,,,,depth,,,,,,\n"
    )
    put("manifest", "frames.csv", b"\x00" + csv)
    rows = [
        {"id": "a", "left": "a/l.png", "right": "a/r.png", "gt": "a/gt.png", "gt_scale": 4,
         "focal": 700, "baseline": 0.5},
        {"left": "b.png", "gt_kind": "depth", "calib": "c.txt"},
    ]
    put("manifest", "frames.json", b"\x01" + json.dumps({"frames": rows}).encode())
    put("manifest", "rows.json", b"\x01" + json.dumps(rows).encode())

    # File trees (see superdense::fuzz::build_tree): entries of (name index, u16 length, bytes).
    names = [
        "im0.png", "im1.png", "disp0.pfm", "disp0GT.pfm", "calib.txt", "imL.png", "imR.png",
        "groundtruth.png", "im2.png", "im6.png", "disp2.png", "image_2/000000_10.png",
        "image_3/000000_10.png", "disp_occ_0/000000_10.png", "calib_cam_to_cam/000000.txt",
        "image/0000000005.png", "velodyne_raw/0000000005.png", "groundtruth_depth/0000000005.png",
        "intrinsics/0000000005.txt", "rgb.txt", "depth.txt", "rgb/1.png", "depth/1.png",
        "image_0.png", "depth_0.png", "image_2_000046.png", "image_3_000046.png",
        "disp_occ_0_000046.png", "calib_000046.txt", "velodyne_000046.bin", "a/im0.png",
        "a/im1.png", "a/disp0.pfm", "a/calib.txt", "b/imL.png", "b/imR.png", "b/groundtruth.png",
        "m.csv",
    ]
    tiny = left.crop((0, 0, 12, 8))
    tiny_png = png(tiny)
    tiny_gray = png(tiny.convert("L"))
    d16 = png(Image.fromarray(raw16[:8, :12]))
    dpfm = pfm(crop[:8, :12])
    calib = (
        b"cam0=[700 0 6; 0 700 4; 0 0 1]\ncam1=[700 0 6; 0 700 4; 0 0 1]\n"
        b"doffs=0\nbaseline=100\nwidth=12\nheight=8\nndisp=16\n"
    )

    def tree(files):
        out = b""
        for name, data in files:
            out += bytes([names.index(name)]) + struct.pack("<H", len(data)) + data
        return out

    put("dataset_folder", "middlebury2014.bin", tree(
        [("im0.png", tiny_png), ("im1.png", tiny_png), ("disp0.pfm", dpfm), ("calib.txt", calib)]))
    put("dataset_folder", "middlebury2001.bin", tree(
        [("imL.png", tiny_png), ("imR.png", tiny_png), ("groundtruth.png", tiny_gray)]))
    put("dataset_folder", "scenes.bin", tree(
        [("a/im0.png", tiny_png), ("a/im1.png", tiny_png), ("a/disp0.pfm", dpfm),
         ("a/calib.txt", calib), ("b/imL.png", tiny_png), ("b/imR.png", tiny_png),
         ("b/groundtruth.png", tiny_gray)]))
    put("dataset_folder", "kitti_stereo.bin", tree(
        [("image_2/000000_10.png", tiny_png), ("image_3/000000_10.png", tiny_png),
         ("disp_occ_0/000000_10.png", d16)]))
    put("dataset_folder", "kitti_depth.bin", tree(
        [("image/0000000005.png", tiny_png), ("velodyne_raw/0000000005.png", d16),
         ("groundtruth_depth/0000000005.png", d16),
         ("intrinsics/0000000005.txt", b"720 0 6\n0 720 4\n0 0 1\n")]))
    put("dataset_folder", "nyu.bin", tree([("image_0.png", tiny_png), ("depth_0.png", d16)]))
    put("dataset_folder", "tum.bin", tree(
        [("rgb.txt", b"# rgb\n1.000 rgb/1.png\n"), ("depth.txt", b"# depth\n1.005 depth/1.png\n"),
         ("rgb/1.png", tiny_png), ("depth/1.png", d16)]))
    put("dataset_folder", "kitti_flat.bin", tree(
        [("image_2_000046.png", tiny_png), ("image_3_000046.png", tiny_png),
         ("disp_occ_0_000046.png", d16)]))
    put("dataset_folder", "manifest.bin", tree(
        [("m.csv", b"id,left,right,gt\nx,im0.png,im1.png,disp0.pfm\n"), ("im0.png", tiny_png),
         ("im1.png", tiny_png), ("disp0.pfm", dpfm)]))

    settings = (
        '(expansion:"s3",guidance:"none",params:{"radius":8,"falloff_px":2.0,"methods":{"adhoc":'
        '{"threshold":20.0},"nearest":{},"none":{},"s3":{"batch":16,"model":(),"patch":(),'
        '"sample_rate":1.0,"seed":0},"slic":{"compactness":10.0,"iterations":10,"segments":0}}},'
        'views:["sparse","expanded","confidence","base","output","error"],show_edges:false,'
        'transform:(zoom:1.0,center:(NaN,NaN)),recent:[],slice_aggregated:true,slice_volume:2,'
        'show_image_edges:false,columns:false,column_methods:["adhoc","slic","s3"],'
        'column_views:["expanded","confidence","error"])'
    )
    put("settings", "stored.ron", settings.encode())
    odd = settings.replace("zoom:1.0", "zoom:0.0").replace("slice_volume:2", "slice_volume:9")
    odd = odd.replace('"radius":8', '"radius":0').replace("recent:[]", 'recent:["a","b"]')
    put("settings", "odd.ron", odd.encode())
    put("settings", "partial.ron", b'(expansion:"adhoc",columns:true)')


def model_metadata():
    """`key=value` lines over the built-in points model's metadata_props (superdense::fuzz)."""
    put("model_metadata", "unchanged.txt", b"")
    put("model_metadata", "rate.txt", b"superdense.sample_rate=0.5\n")
    put("model_metadata", "patch.txt", b"superdense.patch=8\n")
    put("model_metadata", "no_features.txt", b"superdense.features\n")
    put("model_metadata", "channels.txt", b"superdense.channels=r,g,b,nearest_value\n")
    put("model_metadata", "contract1.txt", b"superdense.contract=s3-confidence/1\n")
    put("model_metadata", "norm.txt", b"superdense.rgb_mean=0.4\nsuperdense.rgb_std=0,1,2\n")


def evaluation(folder, shard_folder):
    """eval.json and frame-record seeds from real evaluation folders (see the module doc)."""
    ev, sh = Path(folder), Path(shard_folder)
    put("eval_json", "eval.json", (ev / "eval.json").read_bytes())
    put("eval_json", "shard.json", (sh / "eval.json").read_bytes())
    records = {}
    for f in sorted((ev / "frames").glob("*.json")):
        r = json.loads(f.read_bytes())
        records[r["frame"]] = r

    def only(r, keep):
        r = dict(r)
        r["runs"] = [x for x in r["runs"] if keep(x["run"])]
        return json.dumps(r, separators=(",", ":")).encode()

    output = lambda run: run["guidance"] == "output"
    # Records split by a 0 byte; each seed under libFuzzer's 64 KiB.
    put("frame_record", "two_frames_output.bin",
        only(records["f0"], output) + b"\0" + only(records["f1"], output))
    put("frame_record", "none_and_output.bin", only(
        records["f0"], lambda run: run["expansion"] == "nearest" or run["guidance"] == "output"))
    put("frame_record", "failed_and_one.bin",
        json.dumps(records["bad"]).encode() + b"\0" + only(records["f1"], output))


if __name__ == "__main__":
    import sys
    if sys.argv[1:2] == ["--eval"]:
        evaluation(sys.argv[2], sys.argv[3])
        model_metadata()
    else:
        main()
        model_metadata()
