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
#   1. detection (detect branch): geolift detect-context --all-images --detections D --out F.npy;
#      geolift eval detections D --truth T --labels-out L.npy (raw-score AP); geolift rescore
#      train --features F.npy --labels L.npy --folds 5 --cv-out CV.json, scored by geolift eval
#      detections CV.json (PASCAL AP of the out-of-fold scores), and the ablation: the same with
#      --without G for each feature group G in turn ($DROP_GROUPS).
#   2. segmentation (segment branch): geolift seg-context per photo (with the detections);
#      geolift segment train / apply with --no-context and with the context stacks, trained on
#      the first half of the test photos and applied to the second half; geolift eval labels on
#      the stacked predictions of the second half (mean IoU, per class; label 0 ignored).
#
# The flags are those of the detect and segment branches as they stood at 04:50 UTC on
# 2026-12-20 (cli/detect_command.cc, cli/segment_command.cc; geolift eval labels is on main):
# the brief's `rescore train --drop-group NAME` is `--without NAME` there. Each stage was run
# with GEOLIFT= a copy of that branch's build (05:00-05:10 UTC), before the branches were merged.
#
# Usage: bench/run_recognition_bench.sh [TEST_PHOTOS [PEDESTRIANS_PER_PHOTO]]  (default 40 8)
# Environment: BENCH_WORK (work folder, reused: a finished step is not redone), DROP_GROUPS,
# PHOTO_JITTER (default 0.3), GEOLIFT (another build's geolift, e.g. a branch's).
set -euo pipefail
cd "$(dirname "$0")/.."
photos="${1:-40}"
per_photo="${2:-8}"
geolift="${GEOLIFT:-$PWD/build/bin/geolift}"  # GEOLIFT: another build of geolift
synth="$PWD/build/bin/geolift-synth"
py=/usr/bin/python3
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-recognition-bench.XXXXXX)}"
mkdir -p "$work"
work=$(realpath "$work")
scene="$work/campus"
rec="$scene/recognition"
DROP_GROUPS="${DROP_GROUPS:-score foot prior boxes labels normals}"
jitter="${PHOTO_JITTER:-0.3}"  # the test photos' exposure, white balance and noise (see --help)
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
  "$synth" --out "$scene" --seed 1 --test-photos "$photos" --pedestrians "$per_photo" \
    --photo-jitter "$jitter" >&2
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
ap_of() {  # DETS.json: its PASCAL AP against the truth
  G eval detections "$1" --truth "$rec/truth.json" --json |
    $py -c 'import json,sys; print("%.4f" % json.load(sys.stdin)["average_precision"])'
}
rescored_ap() {  # NAME [--without GROUP]: 5-fold rescoring, the AP of its out-of-fold scores
  local name=$1
  shift
  G rescore train --features "$work/features.npy" --labels "$work/det_labels.npy" --folds 5 \
    --detections "$rec/detections.json" --cv-out "$work/cv_$name.json" \
    --out "$work/rescore_$name.json" "$@" >/dev/null
  ap_of "$work/cv_$name.json"
}
if has_command detect-context && has_command eval detections && has_command rescore train; then
  log "detection context features"
  [ -f "$work/features.npy" ] ||
    G detect-context --all-images --detections "$rec/detections.json" --out "$work/features.npy"
  G eval detections "$rec/detections.json" --truth "$rec/truth.json" \
    --labels-out "$work/det_labels.npy" >/dev/null
  echo "detection AP, raw scores: $(ap_of "$rec/detections.json")"
  echo "detection AP, rescored with the context (5-fold): $(rescored_ap all)"
  for group in $DROP_GROUPS; do
    echo "detection AP, rescored without $group (5-fold): $(rescored_ap "no_$group" --without "$group")"
  done
else
  skip detection "detect-context / eval detections / rescore" detect
fi

# ---- 2. Segmentation (needs the segment branch: seg-context, segment; eval labels is on main).
photos_of() { for n in "$@"; do echo "$scene/test_photos/images/$n"; done; }
truth_of() { for n in "$@"; do echo "$rec/labels/${n%.*}.npy"; done; }
context_of() { for n in "$@"; do echo "$work/seg_context/${n%.*}"; done; }
if has_command seg-context && has_command segment train && has_command eval labels; then
  log "segmentation context stacks"
  while read -r name; do
    [ -d "$work/seg_context/${name%.*}" ] ||
      G seg-context --image "manual/$name" --detections "$rec/detections.json" \
        --out "$work/seg_context/${name%.*}" >/dev/null
  done < "$names"
  mapfile -t train < "$work/train.txt"
  mapfile -t test < "$work/test.txt"
  for mode in colour context; do
    mapfile -t ctx < <(echo --context; context_of "${train[@]}")
    [ "$mode" = colour ] && ctx=(--no-context)
    mapfile -t train_photos < <(photos_of "${train[@]}")
    mapfile -t train_truth < <(truth_of "${train[@]}")
    log "segmentation, $mode: train on ${#train[@]} photos"
    G segment train --images "${train_photos[@]}" --truth "${train_truth[@]}" "${ctx[@]}" \
      --out "$work/segment_$mode.yml" >/dev/null
    mkdir -p "$work/segment_$mode"
    for n in "${test[@]}"; do
      actx=(--context "$work/seg_context/${n%.*}")
      [ "$mode" = colour ] && actx=(--no-context)
      G segment apply --model "$work/segment_$mode.yml" --image "$scene/test_photos/images/$n" \
        "${actx[@]}" --out "$work/segment_$mode/${n%.*}.npy" >/dev/null
    done
    # One evaluation over every test pixel: the maps stacked.
    $py - "$work/segment_$mode" "$rec/labels" "$work/test.txt" <<'EOF'
import sys
import numpy as np
pred_dir, truth_dir, names = sys.argv[1], sys.argv[2], open(sys.argv[3]).read().split()
stems = [n.rsplit(".", 1)[0] for n in names]
np.save(f"{pred_dir}.stacked.npy", np.concatenate([np.load(f"{pred_dir}/{s}.npy") for s in stems]))
np.save(f"{pred_dir}.truth.npy", np.concatenate([np.load(f"{truth_dir}/{s}.npy") for s in stems]))
EOF
    echo "segmentation, $mode:"
    G eval labels "$work/segment_$mode.stacked.npy" "$work/segment_$mode.truth.npy" \
      --legend "$rec/labels.json" --ignore 0
  done
else
  skip segmentation "seg-context / segment" segment
fi
