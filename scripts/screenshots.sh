#!/usr/bin/env bash
# Runs the real window under Xvfb (software Vulkan: lavapipe), drives it with xdotool and saves
# screenshots into screenshots/. Installs what it needs from Debian's packages when missing.
# Usage: bash scripts/screenshots.sh [path/to/superdense]
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/setup.sh
need_display_tools
bin="${1:-target/release/superdense}"
start_xvfb :87
app=
trap 'kill $app $xvfb 2>/dev/null || true' EXIT
"$bin" gui >/tmp/superdense-gui.log 2>&1 &
app=$!
# Wait for the window and the first result (the matcher runs first).
for _ in $(seq 60); do
  xdotool search --name '^superdense$' >/dev/null 2>&1 && break
  sleep 0.5
done
sleep 6
win=$(xdotool search --name '^superdense$' | head -1)
xdotool windowmove "$win" 0 0 windowsize "$win" 1600 1000
# No window manager: give the window the keyboard, or the shortcuts go nowhere.
xdotool windowfocus "$win" 2>/dev/null || true
sleep 1
# Hover the motorcycle in the G_exp view: crosshair in every view, readout at the bottom.
xdotool mousemove 930 230
sleep 1
import -window root screenshots/app_sample.png
# Click the pixel: cost curves of raw, GSM and S³ appear in the plot.
xdotool click 1
sleep 5
xdotool mousemove 930 232
sleep 1
import -window root screenshots/app_slice.png
# Overlay the GT depth edges (E) and zoom in (scroll) around the pointer.
xdotool key e
for _ in 1 2 3 4 5 6; do xdotool click 4; sleep 0.2; done
sleep 1
import -window root screenshots/app_edges_zoom.png
# Compare mode (C): ad-hoc | SLIC | S³ in columns; S³'s network runs with a progress bar.
xdotool key e
xdotool key r
xdotool key c
sleep 2
import -window root screenshots/app_columns_progress.png
sleep 14
xdotool mousemove 700 300
sleep 1
import -window root screenshots/app_columns.png
kill $app 2>/dev/null || true
wait $app 2>/dev/null || true
# The titled figure of the columns, as the app exports it.
"$bin" gui --columns --figure screenshots/figure_columns.png >>/tmp/superdense-gui.log 2>&1
# The dataset browser on an eval folder of the shared Middlebury 2001-2003 scenes (when present).
mb=../shared/data/middlebury_2001_2003
if [ -d "$mb" ]; then
  ev=$(mktemp -d)
  "$bin" eval "$mb" --out "$ev/mb" >>/tmp/superdense-gui.log 2>&1
  "$bin" gui --guidance output --dataset "$ev/mb" --screenshot screenshots/app_dataset_browser.png \
    >>/tmp/superdense-gui.log 2>&1
  rm -rf "$ev"
fi
# The confidence panel on the sample's columns.
"$bin" gui --columns --confidence --screenshot screenshots/app_confidence.png >>/tmp/superdense-gui.log 2>&1
# The inspector on the KITTI edge pixel that docs/RESULTS.md traces (when present).
k=../shared/data/kitti2015_000046
if [ -d "$k" ]; then
  "$bin" gui "$k" --expansion s3 --guidance none --s3-sample-rate 1 --inspect 1204,203 \
    --screenshot screenshots/app_inspector_kitti.png >>/tmp/superdense-gui.log 2>&1
  px=$(mktemp -d)
  "$bin" explain "$k" --x 1204 --y 203 --expansions nearest,s3 --s3-sample-rate 1 --out "$px/px" \
    >>/tmp/superdense-gui.log 2>&1
  cp "$px/px/explain_s3.png" screenshots/explain_kitti_s3.png
  cp "$px/px/explain_nearest.png" screenshots/explain_kitti_nearest.png
  rm -rf "$px"
fi
echo "wrote screenshots/app_sample.png, app_slice.png, app_edges_zoom.png, app_columns_progress.png, app_columns.png, figure_columns.png, app_dataset_browser.png, app_confidence.png, app_inspector_kitti.png, explain_kitti_*.png"
