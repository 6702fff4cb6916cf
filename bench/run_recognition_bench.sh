#!/usr/bin/env bash
# Recognition benchmark (issue 16's acceptance): does the lifted model's context improve pedestrian
# detection and semantic segmentation on the synthetic campus?
#
# Data (runs now, on this branch): geolift-synth renders test photos with pedestrian figures on
# walkable ground (not in the map), the exact truth boxes and per-pixel labels, and a simulated
# detector's output with false boxes on walls, in the sky and of wrong sizes
# (recognition/README.md in the scene folder says what is where). The campus is built as
# bench/run_resection_bench.sh builds it (init, ingest gis, ingest sfm of the exact COLMAP model,
# align by the GCPs, lift), and the test photos are posed by their exact camera files
# (geolift image add). Checked here: every test photo is posed, and the lifted model's labels
# rendered into a posed photo agree with the exact labels.
#
# Then (NEEDS THE detect AND segment BRANCHES; each stage is skipped, saying so, while its command
# is missing from build/bin/geolift):
#   1. detection: geolift detect-context --all-images --detections D --out F.npy; geolift eval
#      detections D --truth T --labels-out L.npy (raw-score AP); geolift rescore train --features
#      F.npy --labels L.npy --folds 5 (cross-validated AP after rescoring), and the ablation: the
#      same with --drop-group G for each feature group G in turn.
#   2. segmentation: geolift seg-context per image; geolift segment train / apply on colour alone
#      and on colour plus context (trained on the first half of the test photos, applied to the
#      second half); geolift eval labels (mean IoU and the per-class table).
#
# ASSUMED INTERFACES (not on this branch when this script was written; adjust here if the
# commands differ):
#   - `geolift detect-context --all-images --detections D.json --out F.npy`: one feature row per
#     detection, in the order of D.json (images in file order, detections in list order);
#   - `geolift eval detections D.json --truth T.json --labels-out L.npy`: prints a line with
#     "ap" (PASCAL VOC, IoU 0.5) and writes per-detection 0/1 labels (1: matches a truth box);
#   - `geolift rescore train --features F.npy --labels L.npy --folds 5 --out M.json
#     [--drop-group NAME]`: prints the cross-validated AP; NAME one of $DROP_GROUPS below
#     (the feature groups of issue 16's F = [s, F_i, F_o, F_b]; override with DROP_GROUPS=...);
#   - `geolift seg-context --image NAME --out DIR [--detections D.json]`: DIR/ holds the stack;
#   - `geolift segment train --images LIST --photos DIR --labels DIR [--context DIR] --out MODEL`
#     and `geolift segment apply --model MODEL --images LIST --photos DIR [--context DIR]
#     --out DIR` (LIST: a file of image names, one a line; labels and predictions as
#     DIR/<stem>.png, uint8 ids of core/labels.h);
#   - `geolift eval labels PRED_DIR --truth LABELS_DIR --images LIST`: mean IoU and per class,
#     label 0 ignored.
#
# Usage: bench/run_recognition_bench.sh [TEST_PHOTOS [PEDESTRIANS_PER_PHOTO]]  (default 40 8)
# Environment: BENCH_WORK (work folder, reused: a finished step is not redone), DROP_GROUPS.
set -euo pipefail
cd "$(dirname "$0")/.."
photos="${1:-40}"
per_photo="${2:-8}"
geolift="$PWD/build/bin/geolift"
synth="$PWD/build/bin/geolift-synth"
py=/usr/bin/python3
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-recognition-bench.XXXXXX)}"
mkdir -p "$work"
work=$(realpath "$work")
scene="$work/campus"
rec="$scene/recognition"
DROP_GROUPS="${DROP_GROUPS:-score foot inverse histograms}"
export GEOLIFT_HOME="$work/home"
unset GEOLIFT_DB
G() { "$geolift" -q "$@"; }
log() { echo "[$(date +%T)] $*" >&2; }
has_command() { "$geolift" "$@" --help >/dev/null 2>&1; }
skip() { echo "SKIPPED $1: geolift $2 is missing (needs the $3 branch)"; }
echo "work folder: $work" >&2
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1 /proc/loadavg)"

# ---- Data (this branch).
if [ ! -f "$rec/README.md" ]; then
  log "generating the campus: $photos test photos, $per_photo pedestrians each"
  "$synth" --out "$scene" --seed 1 --test-photos "$photos" --pedestrians "$per_photo" >&2
fi
echo "raw detector on the data (python check):"
$py bench/score_detections.py "$rec/truth.json" "$rec/detections.json" "$rec/detections_truth.json"

if [ ! -f "$work/lifted" ]; then
  log "building the campus project in $GEOLIFT_HOME"
  G init --crs EPSG:28992 >/dev/null
  G ingest gis "$scene/map.geojson" --label-field class --height-field height_m --replace >/dev/null
  G ingest sfm "$scene/sfm" --name campus --replace >/dev/null
  G align campus --gcp "$scene/gcp.csv" >/dev/null
  G lift >/dev/null
  touch "$work/lifted"
fi
log "posing the test photos by their camera files"
for camera in "$scene"/test_photos/ground_truth/*.json; do
  G image add "$camera" --replace >/dev/null
done
posed=$(G images --json | $py -c 'import json,sys; print(sum(1 for i in json.load(sys.stdin) if i["source"] == "manual"))')
[ "$posed" -eq "$photos" ] || { echo "posed $posed of $photos test photos" >&2; exit 1; }
echo "posed: $posed test photos (source manual)"
# The lifted model's labels through a posed test photo against the photo's exact labels.
G render --image manual/test_0001.jpg --out "$work/render_test_0001" --outputs labels >/dev/null
$py - "$work/render_test_0001/labels.npy" "$rec/labels/test_0001.npy" <<'EOF'
import sys
import numpy as np
model, truth = np.load(sys.argv[1]), np.load(sys.argv[2])
known = (truth > 0) & (model > 0)
agree = float((model[known] == truth[known]).mean())
print(f"posing check: test_0001 model labels agree with the exact labels on {agree:.3f} of "
      f"{known.sum()} pixels")
sys.exit(0 if agree > 0.9 else 1)
EOF
names="$work/images.txt"
ls "$scene/test_photos/images" > "$names"
head -n $((photos / 2)) "$names" > "$work/train.txt"
tail -n +$((photos / 2 + 1)) "$names" > "$work/test.txt"

# ---- 1. Detection (needs the detect branch: detect-context, eval detections, rescore).
if has_command detect-context && has_command eval detections && has_command rescore train; then
  log "detection context features"
  G detect-context --all-images --detections "$rec/detections.json" --out "$work/features.npy"
  echo "raw scores: $(G eval detections "$rec/detections.json" --truth "$rec/truth.json" \
    --labels-out "$work/det_labels.npy")"
  echo "rescored, 5-fold: $(G rescore train --features "$work/features.npy" \
    --labels "$work/det_labels.npy" --folds 5 --out "$work/rescore.json")"
  for group in $DROP_GROUPS; do
    echo "rescored without $group, 5-fold: $(G rescore train --features "$work/features.npy" \
      --labels "$work/det_labels.npy" --folds 5 --drop-group "$group" \
      --out "$work/rescore_no_$group.json")"
  done
else
  skip detection "detect-context / eval detections / rescore" detect
fi

# ---- 2. Segmentation (needs the segment branch: seg-context, segment, eval labels).
if has_command seg-context && has_command segment train && has_command eval labels; then
  log "segmentation context stacks"
  while read -r name; do
    [ -d "$work/seg_context/${name%.*}" ] ||
      G seg-context --image "manual/$name" --detections "$rec/detections.json" \
        --out "$work/seg_context/${name%.*}" >/dev/null
  done < "$names"
  for mode in colour context; do
    ctx=()
    [ "$mode" = context ] && ctx=(--context "$work/seg_context")
    G segment train --images "$work/train.txt" --photos "$scene/test_photos/images" \
      --labels "$rec/labels" "${ctx[@]}" --out "$work/segment_$mode.model"
    G segment apply --model "$work/segment_$mode.model" --images "$work/test.txt" \
      --photos "$scene/test_photos/images" "${ctx[@]}" --out "$work/segment_$mode"
    echo "segmentation, $mode:"
    G eval labels "$work/segment_$mode" --truth "$rec/labels" --images "$work/test.txt"
  done
else
  skip segmentation "seg-context / segment / eval labels" segment
fi
