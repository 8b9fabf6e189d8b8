#!/usr/bin/env bash
# SLIC side by side: scikit-image `slic` and OpenCV ximgproc SLIC (from PyPI, in bench/.venv)
# against `superdense bench`, on the bundled Motorcycle sample and the shared KITTI 2015 frame,
# in one run on the same machine. Usage: bash bench/peers.sh [REPEAT]
set -euo pipefail
cd "$(dirname "$0")/.."
repeat="${1:-10}"
venv=bench/.venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet "scikit-image==0.26.0" "opencv-contrib-python-headless==5.1.0.95" "numpy==2.4.6" "pillow==13.0.0"
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/superdense-target}"
cargo build --release --quiet
bin="$CARGO_TARGET_DIR/release/superdense"
kitti=../shared/data/kitti2015_000046
echo "## machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo
echo "### peers (median of $repeat, 2 threads)"
"$venv/bin/python" bench/slic_peers.py --repeat "$repeat" assets/sample/motorcycle_left.png \
  $( [ -d "$kitti" ] && echo "$kitti/image_2_000046_10.png" )
echo
echo "### superdense (median of $repeat, 2 threads)"
RAYON_NUM_THREADS=2 "$bin" bench --repeat "$repeat"
if [ -d "$kitti" ]; then
  RAYON_NUM_THREADS=2 "$bin" bench "$kitti" --repeat "$repeat"
fi
