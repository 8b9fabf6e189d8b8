#!/usr/bin/env bash
# Fuzzes every parser target (superdense::fuzz::TARGETS) with libFuzzer on stable Rust.
#   bash scripts/fuzz.sh [SECONDS_PER_TARGET=600] [TARGET...]
# One binary (fuzz/), built with LLVM's sanitizer-coverage pass (no nightly flags), runs each
# target from its committed seeds in fuzz/corpus/<target>/ into a working corpus outside the
# clone. A crash or hang lands in fuzz/artifacts/<target>/ (then: fix it, and copy the input to
# fuzz/regressions/<target>/, which `cargo test` replays). One line per target goes to
# fuzz/last-run.tsv (a target not run keeps its row): target, seconds, executions, corpus size,
# result.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-600}"
shift || true
export CARGO_TARGET_DIR="${FUZZ_TARGET_DIR:-/var/tmp/superdense-fuzz-target}"
work="${FUZZ_WORK_DIR:-/var/tmp/superdense-fuzz-work}"
triple="$(rustc -vV | sed -n 's/^host: //p')"
flags="--cfg fuzzing -Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4"
flags+=" -Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table"
flags+=" -Cllvm-args=-sanitizer-coverage-trace-compares -Cdebug-assertions -Coverflow-checks"
if [ "$#" -gt 0 ]; then
    targets=("$@")
else
    targets=()
    for d in fuzz/corpus/*/; do targets+=("$(basename "$d")"); done
fi
# The app (egui, wgpu) only for the `settings` target.
features=(--no-default-features)
for t in "${targets[@]}"; do [ "$t" = settings ] && features=(); done
# --target keeps the flags off build scripts and proc macros.
RUSTFLAGS="$flags" cargo build --release --manifest-path fuzz/Cargo.toml --target "$triple" "${features[@]}"
bin="$CARGO_TARGET_DIR/$triple/release/superdense-fuzz"
out=fuzz/last-run.tsv
printf 'target\tseconds\texecutions\tcorpus\tresult\n' >"$out.partial"
status=0
for t in "${targets[@]}"; do
    mkdir -p "$work/$t" "fuzz/artifacts/$t"
    log="$work/$t.log"
    echo "== $t: ${secs} s" >&2
    rc=0
    start=$SECONDS
    SUPERDENSE_FUZZ_TARGET="$t" "$bin" "$work/$t" "fuzz/corpus/$t" \
        -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 \
        -max_len=65536 -print_final_stats=1 -artifact_prefix="fuzz/artifacts/$t/" \
        >"$log" 2>&1 || rc=$?
    execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)"
    corpus="$(find "$work/$t" -type f | wc -l)"
    if [ "$rc" -eq 0 ]; then result=ok; else result="FAILED (exit $rc; see $log)"; status=1; fi
    printf '%s\t%s\t%s\t%s\t%s\n' "$t" "$((SECONDS - start))" "${execs:-?}" "$corpus" "$result" >>"$out.partial"
    tail -3 "$log" >&2
done
# Rows of targets not run this time stay from the last run.
if [ -f "$out" ]; then
    tail -n +2 "$out" | while IFS=$'\t' read -r name rest; do
        grep -q "^$name"$'\t' "$out.partial" || printf '%s\t%s\n' "$name" "$rest" >>"$out.partial"
    done
fi
mv "$out.partial" "$out"
cat "$out"
exit "$status"
