#!/usr/bin/env bash
# Screenshots of the rerun viewer on superdense recordings, under Xvfb with software Vulkan
# (lavapipe): the viewer's own --screenshot-to renders one frame of the recording's blueprint,
# writes it and exits. Installs Xvfb / Mesa from Debian's packages and the viewer
# (rerun-sdk 0.36.3, scripts/test.sh's venv) when missing.
# Usage: bash scripts/rerun_screenshots.sh [path/to/superdense]
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/setup.sh
need_display_tools
need_rerun_cli
bin="${1:-target/release/superdense}"
work=$(mktemp -d)
export RERUN_ANALYTICS=0 XDG_RUNTIME_DIR="$work"
shot() { # shot RECORDING OUT.png
  Xvfb :91 -screen 0 1700x1100x24 -noreset >/dev/null 2>&1 &
  local xvfb=$!
  sleep 2
  # The pointer outside the window, or a hover tooltip covers the 3D view.
  DISPLAY=:91 xdotool mousemove 1699 1099
  # The viewer exits with an error after writing the screenshot: check the file instead.
  DISPLAY=:91 timeout 400 "$rerun" "$1" --window-size 1600x1000 \
    --screenshot-to "$work/shot.png" 2>"$work/viewer.log" || true
  kill $xvfb 2>/dev/null || true
  wait $xvfb 2>/dev/null || true
  [ -s "$work/shot.png" ] || { echo "no screenshot of $1 (see $work/viewer.log)" >&2; exit 1; }
  convert "$work/shot.png" -resize 50% "$2"
  rm -f "$work/shot.png"
}
"$bin" run --expansion adhoc --guidance gdc --out "$work/sample" --rrd "$work/sample.rrd"
shot "$work/sample.rrd" screenshots/rerun_sample.png
if [ -d ../shared/data/kitti_object_000000 ]; then
  "$bin" run ../shared/data/kitti_object_000000 --expansion adhoc --out "$work/kitti" --rrd "$work/kitti.rrd"
  shot "$work/kitti.rrd" screenshots/rerun_kitti_lidar.png
fi
rm -rf "$work"
echo "wrote screenshots/rerun_*.png"
