# Installers shared by the scripts (source it; nothing runs on its own).

# Xvfb, xdotool, ImageMagick and software Vulkan (lavapipe), from Debian's packages when missing.
need_display_tools() {
  local need=()
  command -v Xvfb >/dev/null || need+=(xvfb)
  command -v xdotool >/dev/null || need+=(xdotool)
  command -v import >/dev/null || need+=(imagemagick)
  [ -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] || need+=(mesa-vulkan-drivers libvulkan1)
  if [ ${#need[@]} -gt 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}"
  fi
}

# The rerun viewer / CLI (rerun-sdk 0.36.3 from PyPI) in a venv outside the clone; sets $rerun.
need_rerun_cli() {
  local tools="${SUPERDENSE_TOOLS:-/var/tmp/superdense-tools}"
  if [ ! -x "$tools/bin/rerun" ]; then
    python3 -m venv "$tools"
    "$tools/bin/pip" install --quiet "rerun-sdk==0.36.3"
  fi
  rerun="$tools/bin/rerun"
}

# onnx + onnxruntime (and numpy) from PyPI in the same venv, for the S³ model parity check, and
# OpenCV for the IP-Basic peer (../shared/tools/ipbasic_peer.py); sets $python.
need_onnxruntime() {
  local tools="${SUPERDENSE_TOOLS:-/var/tmp/superdense-tools}"
  [ -x "$tools/bin/python" ] || python3 -m venv "$tools"
  if ! "$tools/bin/python" -c "import onnxruntime, onnx, numpy" 2>/dev/null; then
    "$tools/bin/pip" install --quiet "onnxruntime==1.20.1" "onnx==1.17.0" "numpy<2.3"
  fi
  if ! "$tools/bin/python" -c "import cv2" 2>/dev/null; then
    "$tools/bin/pip" install --quiet "opencv-python-headless==5.1.0.95"
  fi
  python="$tools/bin/python"
}

# A virtual display for the real window: Xvfb on display $1 (1600×1000), a fresh settings
# store (so an earlier run's persisted layout does not leak in); sets $xvfb to its pid.
start_xvfb() {
  export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
  export XDG_DATA_HOME="$(mktemp -d)"
  export DISPLAY="$1"
  Xvfb "$DISPLAY" -screen 0 1600x1000x24 >/dev/null 2>&1 &
  xvfb=$!
  sleep 1
}
