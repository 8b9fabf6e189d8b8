#!/usr/bin/env bash
# The test command (README, .ci/run): installs what the tests need on a fresh machine, then runs
# `cargo test`. Extra arguments go to cargo test.
# - the rerun CLI (rerun-sdk 0.36.3 from PyPI, in a venv outside the clone) for checking .rrd
#   recordings with `rerun rrd verify` / `rerun rrd print`.
set -euo pipefail
cd "$(dirname "$0")/.."
tools="${SUPERDENSE_TOOLS:-/var/tmp/superdense-tools}"
if [ ! -x "$tools/bin/rerun" ]; then
  python3 -m venv "$tools"
  "$tools/bin/pip" install --quiet "rerun-sdk==0.36.3"
fi
export RERUN_ANALYTICS=0
"$tools/bin/rerun" analytics disable >/dev/null 2>&1 || true
export SUPERDENSE_RERUN="$tools/bin/rerun"
export SUPERDENSE_REQUIRE_RERUN=1
cargo test "$@"
