#!/usr/bin/env bash
# The README's S³ rows for one model: Motorcycle (built-in) at 15 % and 2 %, KITTI 2015 000046
# at 15 % and with 8 scan lines, each under output, GSM and GDC guidance; prints Avg px / bad-3 %
# of the s3 run. Needs ../shared/data/kitti2015_000046 for the KITTI rows (skipped without it).
#
# usage: bash bench/s3_real.sh [MODEL.onnx] [SUPERDENSE] [extra `run` flags ...]
#   MODEL: default the built-in model; SUPERDENSE: default `superdense` on PATH
#   GUIDANCES (environment): the guidances to run, default "output gsm gdc"
set -euo pipefail
cd "$(dirname "$0")/.."
model=${1:-}
exe=${2:-superdense}
shift $(( $# > 2 ? 2 : $# ))
kitti=../shared/data/kitti2015_000046
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
settings=("moto15|" "moto2|--sample uniform:0.02")
if [ -d "$kitti" ]; then
  ka="$kitti --max-disp 128 --focal 721.54 --baseline 0.5327"
  settings+=("kitti15|$ka" "kitti_lines8|$ka --sample lines:8")
fi
echo "| setting | guidance | s3 Avg (px) | s3 bad-3 (%) |"
echo "|---|---|---|---|"
for s in "${settings[@]}"; do
  name=${s%%|*}
  read -r -a args <<<"${s#*|}"
  for g in ${GUIDANCES:-output gsm gdc}; do
    dir=$out/$name-$g
    # shellcheck disable=SC2086
    "$exe" run "${args[@]}" --expansion s3 ${model:+--s3-model "$model"} --guidance "$g" "$@" \
      --out "$dir" >"$dir.log" 2>&1 || { echo "| $name | $g | failed: $(tail -n 1 "$dir.log") | |"; continue; }
    grep '^| s3 |' "$dir.log" | head -n 1 |
      awk -F'|' -v n="$name" -v g="$g" '{gsub(/ /,"",$5); gsub(/ /,"",$8); print "| " n " | " g " | " $5 " | " $8 " |"}'
  done
done
