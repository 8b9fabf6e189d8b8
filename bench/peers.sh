#!/usr/bin/env bash
# Peers side by side, in one run on the same machine: SLIC (scikit-image `slic`, OpenCV ximgproc)
# and stereo (OpenCV StereoSGBM), from PyPI in bench/.venv, against `superdense bench`, on the
# bundled Motorcycle sample and the shared KITTI 2015 frame 000046. Usage: bash bench/peers.sh [REPEAT]
set -euo pipefail
cd "$(dirname "$0")/.."
repeat="${1:-10}"
venv=bench/.venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet "scikit-image==0.26.0" "opencv-contrib-python-headless==5.1.0.95" "numpy==2.4.6" "pillow==13.0.0" "scipy==1.17.1"
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/superdense-target}"
cargo build --release --quiet
bin="$CARGO_TARGET_DIR/release/superdense"
py="$venv/bin/python"
kitti=../shared/data/kitti2015_000046
sample=assets/sample
echo "## machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo
echo "### SLIC peers (median of $repeat, 2 threads)"
"$py" bench/slic_peers.py --repeat "$repeat" "$sample/motorcycle_left.png" \
  $( [ -d "$kitti" ] && echo "$kitti/image_2_000046_10.png" )
echo
echo "### stereo peer (median of $repeat, 2 threads): raw density, valid-only and hole-filled avg / bad-3"
echo "| peer | image | disparities | median ms | min ms | valid % | valid avg / bad-3 | filled avg / bad-3 |"
echo "|---|---|---|---|---|---|---|---|"
"$py" bench/stereo_peers.py --left "$sample/motorcycle_left.png" --right "$sample/motorcycle_right.png" \
  --gt "$sample/motorcycle_disp.npz" --ndisp 64 --repeat "$repeat"
if [ -d "$kitti" ]; then
  "$py" bench/stereo_peers.py --left "$kitti/image_2_000046_10.png" --right "$kitti/image_3_000046_10.png" \
    --gt "$kitti/disp_occ_0_000046_10.png" --ndisp 128 --repeat "$repeat"
fi
echo
echo "### superdense (median of $repeat, 2 threads)"
RAYON_NUM_THREADS=2 "$bin" bench --repeat "$repeat"
if [ -d "$kitti" ]; then
  RAYON_NUM_THREADS=2 "$bin" bench "$kitti" --max-disp 128 --repeat "$repeat"
  echo
  echo "### superdense matcher quality (unguided base D, hole-filled) and KITTI-size peak memory"
  RAYON_NUM_THREADS=2 "$bin" run --expansion none --out /tmp/superdense-bench-mb 2>/dev/null | grep "base D"
  RAYON_NUM_THREADS=2 "$bin" run "$kitti" --max-disp 128 --expansion none --out /tmp/superdense-bench-k 2>/dev/null | grep "base D"
  echo
  echo "peak memory, KITTI 1242x375, 192 disparities, run --guidance gsm (matcher + guided matcher, both views):"
  /usr/bin/time -f "%M KiB max resident, %e s" "$bin" run "$kitti" --max-disp 192 --expansion adhoc \
    --guidance gsm --out /tmp/superdense-bench-k192 2>&1 >/dev/null | tail -1
fi
echo
echo "### GDC: superdense vs the numpy/scipy peer (bench/gdc_peer.py), raw 15 % GT hints, matcher D"
gdc_peer() { # gdc_peer NAME SUPERDENSE-SCENE-ARGS... -- PEER-CALIB-ARGS...
  local name=$1; shift
  local args=()
  while [ "$1" != "--" ]; do args+=("$1"); shift; done; shift
  RAYON_NUM_THREADS=2 "$bin" run "${args[@]}" --expansion none --guidance gdc --out "/tmp/superdense-gdc-$name" >/dev/null 2>&1
  "$py" bench/gdc_peer.py "/tmp/superdense-gdc-$name" "$@" 3 2>/dev/null
  RAYON_NUM_THREADS=2 "$bin" bench "${args[@]}" --what gdc --repeat "$repeat" 2>/dev/null | grep gdc
}
gdc_peer sample -- 994.978 311.193 254.877 0.193001 31.086
if [ -d "$kitti" ]; then
  gdc_peer kitti "$kitti" --max-disp 128 --focal 721.54 --baseline 0.5327 -- 721.54 621 187.5 0.5327 0
  echo "peak memory, KITTI run --guidance gdc:"
  /usr/bin/time -f "%M KiB max resident, %e s" "$bin" run "$kitti" --max-disp 128 --focal 721.54 --baseline 0.5327 \
    --expansion none --guidance gdc --out /tmp/superdense-gdc-k-mem 2>&1 >/dev/null | tail -1
fi
