#!/usr/bin/env bash
# Depth-completion expansions against their peers, interleaved on one machine: ROUNDS rounds of
# `superdense bench --what expand` (nearest, ipbasic fast, ipbasic multiscale, fbs) and the peers
# (IP-Basic in numpy + OpenCV, OpenCV's distanceTransformWithLabels) on the same sparse input:
# KITTI 2015 000046, 15 % of its GT, disparity turned into depth with f·B = 721.54 · 0.5327.
# usage: bash bench/completion_vs_peers.sh [ROUNDS] [SUPERDENSE] [PYTHON]
#   PYTHON: a Python with numpy and opencv-python-headless (default: the test tools' venv)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-6}
bin=${2:-${CARGO_TARGET_DIR:-/var/tmp/superdense-target}/release/superdense}
py=${3:-${SUPERDENSE_TOOLS:-/var/tmp/superdense-tools}/bin/python}
data=../shared/data/kitti2015_000046
peer=../shared/tools/ipbasic_peer.py
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
scene=("$data" --focal 721.54 --baseline 0.5327 --sample uniform:0.15)
"$bin" run "${scene[@]}" --expansion none --guidance none --out "$tmp/none" >/dev/null 2>&1
echo "## $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $("$bin" --version 2>/dev/null || echo superdense)"
echo
echo "| round | method | image | points | threads | median ms | min ms | max ms |"
echo "|---|---|---|---|---|---|---|---|"
for r in $(seq 1 "$rounds"); do
  RAYON_NUM_THREADS=2 "$bin" bench "${scene[@]}" --what expand --expansions nearest,ipbasic,fbs \
    --repeat 7 2>/dev/null | grep '^| expand' | sed "s/^/| $r /"
  RAYON_NUM_THREADS=2 "$bin" bench "${scene[@]}" --what expand --expansions ipbasic \
    --ipbasic-fill multiscale --repeat 7 2>/dev/null | grep '^| expand' | sed "s/^| expand ipbasic/| $r | expand ipbasic (multiscale)/"
  "$py" bench/completion_peers.py --sparse "$tmp/none/expanded.npy" --peer "$peer" \
    --fb "$(python3 -c 'print(721.54 * 0.5327)')" --repeat 7 | sed "s/^/| $r /"
done
