#!/usr/bin/env bash
# Issue 20's cells for one S³ model against the baselines: every frame set below × uniform 15 %,
# uniform 2 %, lines:32 × guidance none (plain and at matched coverage), output and GSM, seeds
# 0-2, through `superdense eval`. Writes OUT/<set>-<signal>-<region>/ (the eval folders, whose
# summary.md/.csv have the means, the 95 % intervals over frames and the spread over seeds), then
# prints one table per set with bench/s3_cells.py.
#
# usage: bash bench/s3_cells.sh OUT SET [MODEL.onnx] [SUPERDENSE]
#   SET: val    the validation frames of the S³ models (teddy, NYU image_7-9; never trained on)
#        eval   the evaluation scenes (Motorcycle, KITTI 2015 000046; never trained or chosen on)
#   MODEL: default the built-in model; SUPERDENSE: default `superdense` on PATH
set -euo pipefail
out=${1:?usage: s3_cells.sh OUT SET [MODEL] [SUPERDENSE]}
set_name=${2:?usage: s3_cells.sh OUT SET [MODEL] [SUPERDENSE]}
model=${3:-}
bin=${4:-superdense}
here=$(cd "$(dirname "$0")" && pwd)
data=$(cd "$here/../../shared/data" && pwd)
mkdir -p "$out"
case $set_name in
  val)
    printf 'teddy\nimage_7\nimage_8\nimage_9\n' >"$out/val.txt"
    frames=("$data/middlebury_2001_2003" "$data/nyu_depth_v2_mini" --frames "$out/val.txt")
    ;;
  eval)
    frames=("$data/middlebury2014_motorcycle_skimage" "$data/kitti2015_000046")
    ;;
  *)
    echo "SET is val or eval, not '$set_name'" >&2
    exit 2
    ;;
esac
for signal in uniform:0.15 uniform:0.02 lines:32; do
  tag=${signal/:/}
  for region in all matched; do
    guidance=none,output,gsm
    [ "$region" = matched ] && guidance=none
    "$bin" eval "${frames[@]}" --expansions nearest,adhoc,slic,s3 ${model:+--s3-model "$model"} \
      --guidance "$guidance" --sample "$signal" --seeds 0,1,2 --region "$region" \
      --out "$out/$set_name-$tag-$region" >"$out/$set_name-$tag-$region.log" 2>&1
  done
done
python3 "$here/s3_cells.py" "$out" "$set_name"
