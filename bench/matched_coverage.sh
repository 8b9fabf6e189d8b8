#!/usr/bin/env bash
# Guidance `none` at matched coverage (issue 20): every expansion read at the coverage of the
# one that covers least on each frame and seed (`eval --region matched`), beside the plain
# scores (`--region all`). Evaluation scenes (Motorcycle, KITTI 000046) and the validation
# frames of the S³ models (teddy, NYU image_7-9). Usage: bash bench/matched_coverage.sh OUT
# [SUPERDENSE]; writes OUT/<set>-<signal>-<region>/ and prints the summaries' rows.
set -euo pipefail
out=${1:?usage: matched_coverage.sh OUT [SUPERDENSE]}
bin=${2:-superdense}
data=$(cd "$(dirname "$0")/../../shared/data" && pwd)
mkdir -p "$out"
printf 'teddy\nimage_7\nimage_8\nimage_9\n' > "$out/val.txt"
for signal in uniform:0.15 uniform:0.02 lines:32; do
  tag=${signal/:/}
  for region in all matched; do
    "$bin" eval "$data/middlebury2014_motorcycle_skimage" "$data/kitti2015_000046" \
      --expansions nearest,adhoc,slic,s3 --guidance none --sample "$signal" --seeds 0,1,2 \
      --no-stereo --region "$region" --out "$out/eval-$tag-$region" > /dev/null
    "$bin" eval "$data/middlebury_2001_2003" "$data/nyu_depth_v2_mini" --frames "$out/val.txt" \
      --expansions nearest,adhoc,slic,s3 --guidance none --sample "$signal" --seeds 0,1,2 \
      --no-stereo --region "$region" --out "$out/val-$tag-$region" > /dev/null
  done
done
for f in "$out"/*/summary.csv; do
  echo "== $f"
  grep -E ',(avg|bad3|mae|rmse|coverage),' "$f"
done
