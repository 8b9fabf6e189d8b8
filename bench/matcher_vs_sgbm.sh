#!/usr/bin/env bash
# The matcher against OpenCV StereoSGBM, interleaved: ROUNDS rounds, each timing SGBM, then
# superdense with 5 paths (SGBM's set), then with the default 8, at full Middlebury size
# (the sample at --scale 4, 2964x2000, 240 disparities: the streamed matcher within the default
# budget) and on KITTI 2015 000046 (128 disparities, the whole volume). Each time is the median
# of REPEAT runs after a warm-up; the last columns are the two ratios of the round.
# Usage: bash bench/matcher_vs_sgbm.sh [ROUNDS] [REPEAT] [full|kitti|both]
# (needs bench/.venv: bench/peers.sh makes it)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${1:-4}"
repeat="${2:-3}"
pairs="${3:-both}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/superdense-target}"
bin="$CARGO_TARGET_DIR/release/superdense"
py=bench/.venv/bin/python
sample=assets/sample
kitti=../shared/data/kitti2015_000046
export RAYON_NUM_THREADS=2

# The median ms of a `superdense bench` row whose method starts with $1.
sd_ms() { awk -F'|' -v m="$1" 'index($2, " " m) == 1 { gsub(/ /, "", $6); print $6; exit }'; }
# The median ms of a stereo_peers.py row.
cv_ms() { awk -F'|' '/StereoSGBM/ { gsub(/ /, "", $5); print $5; exit }'; }

round() { # name, sgbm args…, -- superdense args…, -- row prefix
  local name="$1"; shift
  local cv=() sd=()
  while [ "$1" != -- ]; do cv+=("$1"); shift; done; shift
  while [ "$1" != -- ]; do sd+=("$1"); shift; done; shift
  local row="$1"
  local s p5 p8
  s=$("$py" bench/stereo_peers.py "${cv[@]}" --repeat "$repeat" | cv_ms)
  p5=$("$bin" bench "${sd[@]}" --what stereo --repeat "$repeat" --paths 5 2>/dev/null | sd_ms "$row")
  p8=$("$bin" bench "${sd[@]}" --what stereo --repeat "$repeat" --paths 8 2>/dev/null | sd_ms "$row")
  echo "| $name | $s | $p5 | $p8 | $(awk -v a="$p5" -v b="$s" 'BEGIN { printf "%.2f", a / b }') | $(awk -v a="$p8" -v b="$s" 'BEGIN { printf "%.2f", a / b }') |"
}

echo "## machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F)"
echo "| pair | SGBM ms | --paths 5 ms | --paths 8 ms | 5 / SGBM | 8 / SGBM |"
echo "|---|---|---|---|---|---|"
for _ in $(seq "$rounds"); do
  [ "$pairs" = kitti ] || round "2964x2000, 240 disp." --left "$sample/motorcycle_left.png" --right "$sample/motorcycle_right.png" \
    --gt "$sample/motorcycle_disp.npz" --ndisp 240 --scale 4 -- --scale 4 --max-disp 60 -- \
    "stereo streamed matcher"
  if [ -d "$kitti" ] && [ "$pairs" != full ]; then
    round "KITTI 000046, 128 disp." --left "$kitti/image_2_000046_10.png" \
      --right "$kitti/image_3_000046_10.png" --gt "$kitti/disp_occ_0_000046_10.png" --ndisp 128 -- \
      "$kitti" --max-disp 128 -- "stereo full matcher"
  fi
done
