# Shared by the bench scripts (sourced, after `geolift` is set and the shell is at the repository's
# root): a work folder with a GEOLIFT_HOME of its own, and the lifted Delft model in it.

# bench_workspace PREFIX: sets `shared` (the shared data), `work` (BENCH_WORK, else a new
# /tmp/PREFIX.XXXXXX) and GEOLIFT_HOME=$work/home (GEOLIFT_DB unset); defines G (geolift -q) and
# log (a timed line on stderr).
bench_workspace() {
  shared="${GEOLIFT_SHARED_DATA:-$PWD/../shared/data}"
  [ -d "$shared/delft" ] || shared=/work/shared/data
  work="${BENCH_WORK:-$(mktemp -d "/tmp/$1.XXXXXX")}"
  mkdir -p "$work"
  work=$(realpath "$work")
  export GEOLIFT_HOME="$work/home"
  unset GEOLIFT_DB
}
G() { "$geolift" -q "$@"; }
log() { echo "[$(date +%T)] $*" >&2; }

# lift_delft_model full|examples: init, the 12 BGT layers, both AHN3 clouds (EPSG:7415), geolift
# lift (its report in $work/lift.json); sets `url`. full: the AHN3 crops of ../shared/data/delft
# (849k points); examples: the thinned clouds of examples/delft, as scripts/demo.sh uses them.
lift_delft_model() {
  local bgt las
  if [ "$1" = full ]; then
    bgt=("$shared"/delft/bgt_sqlite/*.sqlite)
    las=("$shared/delft/ahn3_las/ahn3_cropped_1.las" "$shared/delft/ahn3_las/ahn3_cropped_2.las")
  else
    bgt=("$PWD"/examples/delft/bgt/*.sqlite)
    las=("$PWD/examples/delft/ahn3_thinned_1.las" "$PWD/examples/delft/ahn3_thinned_2.las")
  fi
  log "the Delft model ($1 data) in $GEOLIFT_HOME"
  G init --crs EPSG:28992 >/dev/null
  G ingest gis "${bgt[@]}" --replace >/dev/null
  G ingest sfm "${las[0]}" --name ahn3_delft_1 --crs EPSG:7415 --replace >/dev/null
  G ingest sfm "${las[1]}" --name ahn3_delft_2 --crs EPSG:7415 --replace >/dev/null
  G lift --json >"$work/lift.json"
  url=$(G db url)
}

# pg_cpu_ticks: utime + stime of the workspace's postmaster, of its exited (reaped) children, and
# of its live children, in clock ticks (the database's CPU over a run: the difference).
pg_cpu_ticks() {
  local pm sum=0 pid stat rest f
  pm=$(head -1 "$GEOLIFT_HOME/pgdata/postmaster.pid")
  for pid in $pm $(cat /proc/"$pm"/task/*/children 2>/dev/null); do
    stat=$(cat /proc/"$pid"/stat 2>/dev/null) || continue
    rest=${stat##*) }   # fields from 3 on (the name may hold spaces)
    read -r -a f <<<"$rest"
    # f[0] is field 3: utime = field 14 = f[11], stime f[12], cutime f[13], cstime f[14].
    sum=$((sum + f[11] + f[12]))
    [ "$pid" = "$pm" ] && sum=$((sum + f[13] + f[14]))
  done
  echo "$sum"
}

# campus_copies CAMPUS SCALE OUT: a GeoPackage of SCALE copies of the campus footprints (layer
# tudcampus_xSCALE) on a 10-column grid, 1,500 m x 1,800 m apart (the campus spans 1,349 m x
# 1,683 m), every attribute kept, by GDAL's SQLite dialect (SpatiaLite's ST_Translate).
campus_copies() {
  local campus=$1 s=$2 out=$3 fields layer
  [ -f "$out" ] && return 0
  fields=$(ogrinfo -so -al "$campus" | grep -E '^[A-Za-z_][A-Za-z0-9_]*: [A-Za-z]+ \(' | cut -d: -f1 | sed 's/^/f./' | paste -sd, -)
  layer=$(ogrinfo -so -q "$campus" | sed -n 's/^1: \([^ ]*\).*/\1/p')
  ogr2ogr -f GPKG "$out" "$campus" -dialect sqlite -nln "tudcampus_x$s" -nlt MULTIPOLYGON \
    -sql "WITH RECURSIVE k(i) AS (SELECT 0 UNION ALL SELECT i + 1 FROM k WHERE i < $s - 1)
          SELECT ST_Translate(f.geometry, (k.i % 10) * 1500.0, (k.i / 10) * 1800.0, 0) AS geometry, $fields, k.i AS copy
          FROM \"$layer\" f, k"
}

# bench_cleanup: for `trap bench_cleanup EXIT`: stops the workspace's database and removes $work
# unless BENCH_KEEP is set (or the database did not stop).
bench_cleanup() {
  local ok=1
  if [ -d "$GEOLIFT_HOME/pgdata" ]; then
    "$geolift" -q db stop >/dev/null 2>&1 || true
    [ -f "$GEOLIFT_HOME/pgdata/postmaster.pid" ] && ok=0
  fi
  if [ -z "${BENCH_KEEP:-}" ] && [ "$ok" = 1 ]; then rm -rf "$work"; fi
}

# colmap_register_test_photos DATABASE MODEL SCENE OUT: COLMAP 3.8's image_registrator (CPU) on a
# synthetic scene's test photos (SCENE/test_photos: images/, ground_truth/*.json camera files),
# into the model MODEL with a copy of DATABASE in OUT: each photo extracted with its true PINHOLE
# intrinsics, exhaustive matching, registration with the intrinsics fixed. Writes
# OUT/sparse_out/images.txt (the registered poses, SfM frame) and OUT/times ("start end", epoch
# seconds, extraction to registration).
colmap_register_test_photos() {
  local database=$1 model=$2 scene=$3 out=$4
  rm -rf "$out" && mkdir -p "$out/sparse_out"
  cp "$database" "$out/database.db"
  local t0 t1 gt name params
  t0=$(date +%s.%N)
  for gt in "$scene"/test_photos/ground_truth/*.json; do
    name=$(/usr/bin/python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["name"])' "$gt")
    params=$(/usr/bin/python3 -c 'import json,sys; print(",".join(map(str, json.load(open(sys.argv[1]))["params"])))' "$gt")
    echo "$name" > "$out/list.txt"
    colmap feature_extractor --database_path "$out/database.db" \
      --image_path "$scene/test_photos/images" --image_list_path "$out/list.txt" \
      --ImageReader.camera_model PINHOLE --ImageReader.camera_params "$params" \
      --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads 2 >/dev/null 2>&1
  done
  colmap exhaustive_matcher --database_path "$out/database.db" --SiftMatching.use_gpu 0 \
    --SiftMatching.num_threads 2 >/dev/null 2>&1
  colmap image_registrator --database_path "$out/database.db" --input_path "$model" \
    --output_path "$out/sparse_out" --Mapper.ba_refine_focal_length 0 \
    --Mapper.ba_refine_extra_params 0 >/dev/null 2>&1 || true
  t1=$(date +%s.%N)
  colmap model_converter --input_path "$out/sparse_out" --output_path "$out/sparse_out" \
    --output_type TXT >/dev/null 2>&1 || true
  echo "$t0 $t1" > "$out/times"
}

# run_interleaved_trials VARIANT...: $trials rounds of run_variant VARIANT (the caller's), one of each
# per round, into a fresh $work/trials.txt, with the load average logged before and after each round.
run_interleaved_trials() {
  local i v
  : >"$work/trials.txt"
  log "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
  for ((i = 0; i < trials; i++)); do
    for v in "$@"; do run_variant "$v"; done
    log "load average after trial $((i + 1)): $(cut -d' ' -f1-3 /proc/loadavg)"
  done
}
