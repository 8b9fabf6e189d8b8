#!/usr/bin/env bash
# Chooses GSM's consistency-check rule (`--gsm-trust`) on held-out synthetic scenes, never on a
# real one: renders COUNT scenes with examples/synth_scenes.rs (as `superdense train` renders
# them, from seeds no training run uses), runs every expansion under GSM on each for each trust
# value and signal, and prints the pixel-weighted Avg px / bad-3 % over the scenes.
#
# usage: bash bench/gsm_trust.sh [COUNT] [SIGNALS] [TRUSTS]
#   defaults: 16 "uniform:0.15 uniform:0.02 lines:8" "1 0.99 0.95 0.9 0.8 0.7 0.5 0.3 0.1 0.01 0"
# environment (all optional): EXPANSIONS (default "none nearest adhoc slic s3"), MODEL (an ONNX
# file for s3; default the built-in model), BIN_DIR (a target profile folder holding
# `superdense` and `examples/synth_scenes` already built; default: build them in release),
# RUN_FLAGS (more `run` flags for every run, e.g. "--s3-sample-rate 1")
set -euo pipefail
cd "$(dirname "$0")/.."
count=${1:-16}
signals=${2:-"uniform:0.15 uniform:0.02 lines:8"}
trusts=${3:-"1 0.99 0.95 0.9 0.8 0.7 0.5 0.3 0.1 0.01 0"}
expansions=${EXPANSIONS:-"none nearest adhoc slic s3"}
model=${MODEL:-}
if [ -z "${BIN_DIR:-}" ]; then
  cargo build --release --bin superdense --example synth_scenes >&2
  BIN_DIR=${CARGO_TARGET_DIR:-target}/release
fi
bin=$BIN_DIR/superdense
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$BIN_DIR/examples/synth_scenes" "$work/scenes" "$count" >&2
for signal in $signals; do
  for trust in $trusts; do
    for scene in "$work"/scenes/*/; do
      for e in $expansions; do
        "$bin" run --left "$scene/left.png" --right "$scene/right.png" --gt "$scene/disp.npy" \
          --max-disp 32 --sample "$signal" --expansion "$e" --guidance gsm --gsm-trust "$trust" \
          ${model:+--s3-model "$model"} ${RUN_FLAGS:-} --out "$work/runs/$signal/$trust/$(basename "$scene")/$e" >/dev/null
      done
    done
    python3 - "$work/runs/$signal/$trust" "$signal" "$trust" "$expansions" <<'PY'
import json, pathlib, sys
root, signal, trust = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3]
cells = []
for e in sys.argv[4].split():
    s = b = n = 0.0
    for m in sorted(root.glob(f"*/{e}/metrics.json")):
        a = json.loads(m.read_text())["runs"][0]["metrics"]["all"]
        s += a["avg"] * a["count"]; b += a["bad3"] * a["count"]; n += a["count"]
    cells.append(f"{e} {s / n:.3f} / {b / n:.2f}")
print(f"| {signal} | {trust} | " + " | ".join(cells) + " |")
PY
  done
done
