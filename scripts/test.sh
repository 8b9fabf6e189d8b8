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
# The real frames of ../shared/data (KITTI, NYU; kept outside the clone by their terms), beside
# the clone, or beside the repository it was cloned from (a clean clone elsewhere on the same
# machine, as CI makes); SUPERDENSE_SHARED_DATA overrides both. Found: every test that uses them
# runs and must find them. Not found: those tests are skipped by name and counted at the end,
# unless SUPERDENSE_REQUIRE_SHARED is set (.ci/run sets it), which stops here.
shared_data="${SUPERDENSE_SHARED_DATA:-}"
if [ -z "$shared_data" ]; then
    origin="$(git config --get remote.origin.url 2>/dev/null || true)"
    origin="${origin#file://}"
    for d in ../shared/data "${origin:+$origin/../shared/data}"; do
        if [ -n "$d" ] && [ -d "$d" ]; then shared_data="$(cd "$d" && pwd)"; break; fi
    done
fi
if [ -n "$shared_data" ] && [ -d "$shared_data" ]; then
    export SUPERDENSE_SHARED_DATA="$shared_data"
    export SUPERDENSE_REQUIRE_SHARED=1
    cargo test "$@"
    exit
fi
if [ -n "${SUPERDENSE_REQUIRE_SHARED:-}" ]; then
    echo "scripts/test.sh: the real frames (../shared/data beside the clone, or SUPERDENSE_SHARED_DATA) are missing, and SUPERDENSE_REQUIRE_SHARED is set" >&2
    exit 1
fi
echo "scripts/test.sh: the KITTI/NYU frames (../shared/data) are not here: the tests that need them are skipped (docs/DATASETS.md says where to get them)" >&2
skiplog="$(mktemp "${TMPDIR:-/tmp}/superdense-skipped.XXXXXX")"
trap 'rm -f "$skiplog"' EXIT
export SUPERDENSE_SKIP_LOG="$skiplog"
rc=0
cargo test "$@" || rc=$?
# One line per test: `skipped NAME` (it stopped) or `shortened NAME` (it went on without them).
sort -u "$skiplog" | sed 's/^\([a-z]*\) /  \1: /' >&2
n="$(sort -u "$skiplog" | grep -c '^skipped ' || true)"
m="$(sort -u "$skiplog" | grep -c '^shortened ' || true)"
[ "$m" -eq 0 ] || echo "$m tests ran without the frames they could use" >&2
echo "$n tests skipped: the KITTI/NYU frames are not here — see docs/DATASETS.md" >&2
exit "$rc"
