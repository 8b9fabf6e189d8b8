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
# Beside the clone, or beside the repository it was cloned from (a clean clone elsewhere on the
# same machine, as CI makes); SUPERDENSE_SHARED_DATA overrides both.
shared_data="${SUPERDENSE_SHARED_DATA:-}"
if [ -z "$shared_data" ]; then
    origin="$(git config --get remote.origin.url 2>/dev/null || true)"
    origin="${origin#file://}"
    for d in ../shared/data "${origin:+$origin/../shared/data}"; do
        if [ -n "$d" ] && [ -d "$d" ]; then shared_data="$(cd "$d" && pwd)"; break; fi
    done
fi
if [ -z "$shared_data" ] || [ ! -d "$shared_data" ]; then
    echo "scripts/test.sh: the real frames (../shared/data beside the clone, or SUPERDENSE_SHARED_DATA) are missing" >&2
    exit 1
fi
export SUPERDENSE_SHARED_DATA="$shared_data"
export SUPERDENSE_REQUIRE_SHARED=1
cargo test "$@"
