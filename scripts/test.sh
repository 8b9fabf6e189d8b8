#!/usr/bin/env bash
# The test command (README, .ci/run): installs what the tests need on a fresh machine, then runs
# `cargo test`. Extra arguments go to cargo test.
# - the rerun CLI (rerun-sdk 0.36.3 from PyPI, in a venv outside the clone) for checking .rrd
#   recordings with `rerun rrd verify` / `rerun rrd print`;
# - onnx + onnxruntime (same venv) for reading the S³ model files independently of tract.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/setup.sh
need_display_tools
need_rerun_cli
need_onnxruntime
export SUPERDENSE_PYTHON="$python"
export SUPERDENSE_REQUIRE_ORT=1
export RERUN_ANALYTICS=0
"$rerun" analytics disable >/dev/null 2>&1 || true
export SUPERDENSE_RERUN="$rerun"
export SUPERDENSE_REQUIRE_RERUN=1
# The real frames of ../shared/data (KITTI, NYU; kept outside the clone by their terms): the
# tests that use them fail instead of skipping when they are missing.
if [ ! -d ../shared/data ]; then
    echo "scripts/test.sh: ../shared/data (the real frames beside the clone) is missing" >&2
    exit 1
fi
export SUPERDENSE_REQUIRE_SHARED=1
cargo test "$@"
