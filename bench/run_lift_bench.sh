#!/usr/bin/env bash
# Lift benchmark (issue 4), side by side in one run on one embedded PostGIS server:
#   1. Delft end to end, files to CityJSON: init, ingest gis (the 12 BGT layers in one command),
#      ingest sfm of both AHN3 LAS files, lift, export cityjson. Each step timed on its own, on a
#      running server (no project database before the trial: init makes it) and with the server
#      start in front (stopped before the trial); the same job in one command, geolift build
#      (without a project database, into an empty one, and again on its own project); plus the
#      very first command in a new GEOLIFT_HOME (initdb).
#   2. LoD1 extrusion of Delft's 160 building footprints: geolift lift --label building (the default
#      rules, which lift every feature so that neighbours stitch, and store the buildings) and a
#      buildings-only rule file, beside PostGIS's ST_Extrude (SFCGAL) of the same footprints by the
#      same heights (roof - base from geolift.meshes), in the same database.
#   3. TU Delft campus (1,529 footprints, default heights) x1, x10, x100 shifted copies: geolift
#      lift with storage (a first lift: meshes truncated before each trial), per feature; and
#      ST_Extrude of the x1 set beside it.
# Every trial starts after `sync` (and a CHECKPOINT of the server), the variants run interleaved
# (trial 1 of each, then trial 2 of each, ...), and the tables report medians. Wall clock of whole
# commands; also the CPU time of the geolift process (user + sys, from bash's `times`) and of the
# server processes that ended meanwhile (the postmaster's reaped-children time, 10 ms ticks: the
# command's backend, plus any autovacuum worker), which this shared, noisy 2-core machine inflates
# far less than the wall clock. Note: the embedded cluster makes its project database as a copy of
# a template database that holds PostGIS and the schema.
#
# Usage: bench/run_lift_bench.sh [BUILD_DIR] [TRIALS]     (defaults: build, 5)
#   GEOLIFT_BIN=/path/to/geolift overrides BUILD_DIR/bin/geolift.
#   BENCH_WORK=DIR   work directory (default: a new /tmp/bench-lift.XXXXXX, removed at the end
#                    unless BENCH_KEEP=1); its GEOLIFT_HOME is BENCH_WORK/home (stopped at the end)
#   BENCH_PARTS="1 2 3"  which parts to run; BENCH_SCALES="1 10 100" the campus copies
#   BENCH_PROFILE=1  afterwards, perf profiles (cpu-clock) of one Delft init, lift and export and
#                    one campus x10 lift, into BENCH_WORK/profile (see "profiles" below)
# Needs ogr2ogr (GDAL with SpatiaLite for the copies), psql, jq; the shared data (../shared/data or
# GEOLIFT_SHARED_DATA).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)

trials=5
build="$root/build"
for a in "$@"; do
  if [[ $a =~ ^[0-9]+$ ]]; then trials=$a; else build=$a; fi  # a relative BUILD_DIR: from here
done
geolift=$(realpath -m "${GEOLIFT_BIN:-$build/bin/geolift}")
[ -x "$geolift" ] || { echo "no geolift binary at $geolift" >&2; exit 2; }
cd "$root"
parts="${BENCH_PARTS:-1 2 3}"
scales="${BENCH_SCALES:-1 10 100}"
data="${GEOLIFT_SHARED_DATA:-$PWD/../shared/data}"
[ -d "$data/delft" ] || data=/work/shared/data
work="${BENCH_WORK:-$(mktemp -d /tmp/bench-lift.XXXXXX)}"
mkdir -p "$work"
export GEOLIFT_HOME="$work/home"
unset GEOLIFT_DB
source "$root/bench/bench_lib.sh"  # campus_copies (its G and log are these)
G() { "$geolift" -q "$@"; }

cleanup() {
  # Stop every server this script started before anything is removed.
  local ok=1
  for h in "$GEOLIFT_HOME" "$work"/cold*; do
    [ -d "$h/pgdata" ] || continue
    GEOLIFT_HOME="$h" "$geolift" -q db stop >/dev/null 2>&1 || true
    [ -f "$h/pgdata/postmaster.pid" ] && ok=0
  done
  if [ -z "${BENCH_KEEP:-}" ] && [ "$ok" = 1 ]; then rm -rf "$work"; fi
}
trap cleanup EXIT

G db start >/dev/null
server_url=$(G db url)
admin_url="${server_url/@\/geolift?/@/postgres?}"
db_url() { echo "${server_url/@\/geolift?/@/$1?}"; }
psql_admin() { psql "$admin_url" -XqAt -v ON_ERROR_STOP=1 "$@"; }
psql_db() { local db=$1; shift; psql "$(db_url "$db")" -XqAt -v ON_ERROR_STOP=1 "$@"; }
fresh_db() {  # fresh_db NAME: an empty project database as geolift's embedded cluster makes it
  # (a copy of its template, which holds PostGIS and the schema; `db start` made the template)
  psql_admin -c "DROP DATABASE IF EXISTS \"$1\" WITH (FORCE)" \
    -c "CREATE DATABASE \"$1\" TEMPLATE geolift_template" \
    -c "ALTER DATABASE \"$1\" SET search_path = geolift, public"
}
drop_db() { psql_admin -c "DROP DATABASE IF EXISTS \"$1\" WITH (FORCE)"; }
settle() { psql_admin -c CHECKPOINT; sync; sleep 0.2; }  # (the sleep: earlier backends are reaped)

# --- measurement -----------------------------------------------------------------------------
# step KEY CMD...: runs CMD (stdout to $work/out.KEY) and records, for this trial, its wall time,
# the CPU time of the process and the CPU time of the server backends that ended meanwhile.
declare -A T   # KEY -> space-separated values (one per trial); KEY.cpu, KEY.srv alike
postmaster_pid() { head -1 "$GEOLIFT_HOME/pgdata/postmaster.pid"; }
server_ticks() {  # reaped-children user + sys ticks of the postmaster -> $ticks
  local st
  read -r -a st <"/proc/$pm/stat"
  ticks=$((st[15] + st[16]))
}
child_cpu() {  # the shell's children user + sys -> $cpu ("XmY.YYYs XmY.YYYs")
  times >"$work/times"
  { read -r _; read -r cpu; } <"$work/times"
}
secs() { awk -v s="$1" 'BEGIN { n = split(s, a, /[ms ]+/); t = 0; for (i = 1; i + 1 <= n; i += 2) t += a[i] * 60 + a[i + 1]; printf "%.3f", t }'; }
step() {
  local key=$1; shift
  local t0 t1 c0 c1 s0 s1
  pm=$(postmaster_pid)
  server_ticks; s0=$ticks
  child_cpu; c0=$cpu
  t0=$EPOCHREALTIME
  "$@" >"$work/out.$key"
  t1=$EPOCHREALTIME
  child_cpu; c1=$cpu
  sleep 0.1  # let the backend exit and be reaped (outside the timing)
  server_ticks; s1=$ticks
  T[$key]+="$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f", b - a}') "
  T[$key.cpu]+="$(awk -v a="$(secs "$c0")" -v b="$(secs "$c1")" 'BEGIN {printf "%.3f", b - a}') "
  T[$key.srv]+="$(awk -v a="$s0" -v b="$s1" 'BEGIN {printf "%.2f", (b - a) / 100}') "
}
record() { T[$1]+="$2 "; }  # record KEY VALUE
median() { sort -g | awk '{a[NR]=$1} END {if (NR == 0) print "-"; else if (NR % 2) print a[(NR+1)/2]; else printf "%.3f\n", (a[NR/2]+a[NR/2+1])/2}'; }
med() { printf '%s\n' ${T[$1]:-} | median; }
sum_keys() {  # sum_keys OUTKEY KEY...: per-trial sums of the keys (same trial count)
  local out=$1; shift
  local -a acc=()
  local k v i
  for k in "$@"; do
    i=0
    for v in ${T[$k]}; do acc[i]=$(awk -v a="${acc[i]:-0}" -v b="$v" 'BEGIN {printf "%.3f", a + b}'); i=$((i + 1)); done
  done
  T[$out]="${acc[*]} "
}
ratio() { awk -v a="$1" -v b="$2" 'BEGIN {if (a > 0) printf "%.2f", b / a; else print "-"}'; }
fmt_ms() { awk -v s="$1" 'BEGIN {printf "%.0f", s * 1000}'; }
json_seconds() {  # json_seconds PREFIX FILE: load/lift/store of a `lift --json` report
  record "$1.load" "$(jq -r '.seconds.load * 1000 | round / 1000' "$2")"
  record "$1.compute" "$(jq -r '.seconds.lift * 1000 | round / 1000' "$2")"
  record "$1.store" "$(jq -r '.seconds.store * 1000 | round / 1000' "$2")"
  record "$1.triangles" "$(jq -r '.triangles' "$2")"
}
# psql_timed KEY DB SQL: the query's time by \timing (KEY.q) and the psql process's (KEY).
psql_timed() {
  step "$1" psql "$(db_url "$2")" -XqAt -v ON_ERROR_STOP=1 -c '\timing on' -c "$3"
  record "$1.q" "$(awk '/^Time: / {printf "%.4f", $2 / 1000}' "$work/out.$1" | tail -1)"
}
log() { echo "[$(date +%T)] $*" >&2; }

bgt=("$data"/delft/bgt_sqlite/*.sqlite)
las1="$data/delft/ahn3_las/ahn3_cropped_1.las"
las2="$data/delft/ahn3_las/ahn3_cropped_2.las"
campus="$data/tudcampus/tudcampus.geojson"

# --- 1. Delft end to end -----------------------------------------------------------------------
build_args=(build "$work/delft.build.city.json" --crs EPSG:28992 --gis "${bgt[@]}"
            --points "$las1" "$las2" --points-crs EPSG:7415 --json)
json_build() {  # json_build PREFIX FILE: the steps of a `build --json` report
  local k
  for k in connect init gis points lift export commit total; do
    record "$1.$k" "$(jq -r ".seconds.$k * 1000 | round / 1000" "$2")"
  done
  record "$1.lift.compute" "$(jq -r '.lift.seconds.lift * 1000 | round / 1000' "$2")"
  record "$1.lift.store" "$(jq -r '.lift.seconds.store * 1000 | round / 1000' "$2")"
  record "$1.triangles" "$(jq -r '.lift.triangles' "$2")"
}
delft_steps() {  # delft_steps PREFIX
  # Process start alone (not part of the job): geolift-full, which init, ingest and build run in
  # (through the front), and the front geolift alone, which lift and export run in.
  step "$1.version" G --version
  step "$1.front" G lift --help
  step "$1.init" G init --crs EPSG:28992
  step "$1.gis" G ingest gis "${bgt[@]}"
  step "$1.las1" G ingest sfm "$las1" --name ahn3_1 --crs EPSG:7415
  step "$1.las2" G ingest sfm "$las2" --name ahn3_2 --crs EPSG:7415
  step "$1.lift" G lift --json
  json_seconds "$1.lift" "$work/out.$1.lift"
  step "$1.export" G export cityjson "$work/delft.city.json"
}
if [[ " $parts " == *" 1 "* ]]; then
  log "part 1: Delft end to end, $trials trials"
  for ((i = 0; i < trials; i++)); do
    # (a) the user's server is running, no project database: geolift makes it (from its
    # template) at the first command, init.
    drop_db geolift
    settle
    delft_steps warm
    # (a') the same job in one command, `geolift build`: no project database before it; an empty
    # one (made from the template, as geolift makes it, outside the timing); and again on the
    # project that build just made (the layers and clouds are swapped for the same ones).
    drop_db geolift
    settle
    step build.new G "${build_args[@]}"
    json_build build.new "$work/out.build.new"
    fresh_db geolift
    settle
    step build.empty G "${build_args[@]}"
    json_build build.empty "$work/out.build.empty"
    settle
    step build.again G "${build_args[@]}"
    # (b) with the server start: the same, the server stopped before (the start makes the
    # project database).
    drop_db geolift
    settle
    G db stop >/dev/null
    sync
    t0=$EPOCHREALTIME
    G db start >/dev/null
    record cold.start "$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN {printf "%.3f", b - a}')"
    delft_steps cold
    # (c) the first command in a new GEOLIFT_HOME: initdb, server start, database, migrations.
    home="$work/cold$i"
    sync
    t0=$EPOCHREALTIME
    GEOLIFT_HOME="$home" G init --crs EPSG:28992 >/dev/null
    record first.init "$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN {printf "%.3f", b - a}')"
    GEOLIFT_HOME="$home" G db stop >/dev/null
    [ -f "$home/pgdata/postmaster.pid" ] || rm -rf "$home"
  done
  for v in warm cold; do
    sum_keys "$v.total" "$v.init" "$v.gis" "$v.las1" "$v.las2" "$v.lift" "$v.export"
    sum_keys "$v.total.cpu" "$v.init.cpu" "$v.gis.cpu" "$v.las1.cpu" "$v.las2.cpu" "$v.lift.cpu" "$v.export.cpu"
    sum_keys "$v.total.srv" "$v.init.srv" "$v.gis.srv" "$v.las1.srv" "$v.las2.srv" "$v.lift.srv" "$v.export.srv"
    sum_keys "$v.total.allcpu" "$v.total.cpu" "$v.total.srv"
  done
  sum_keys cold.total_start cold.total cold.start
  delft_report=$work/out.warm.lift
  delft_features=$(jq -r '.features' "$delft_report")
  delft_points=$(jq -r '.points' "$delft_report")
  delft_buildings=$(jq -r '.buildings' "$delft_report")
  delft_tris=$(jq -r '.triangles' "$delft_report")
  delft_rules=$(jq -r '.features_per_rule | to_entries | map("\(.key) \(.value)") | join(", ")' "$delft_report")
fi

# --- 2. Delft buildings: geolift vs ST_Extrude ----------------------------------------------------
if [[ " $parts " == *" 2 "* ]]; then
  log "part 2: Delft buildings, geolift vs ST_Extrude, $trials trials"
  if [[ " $parts " != *" 1 "* ]]; then  # a lifted Delft project
    fresh_db geolift
    G init --crs EPSG:28992 >/dev/null
    G ingest gis "${bgt[@]}" >/dev/null
    G ingest sfm "$las1" --name ahn3_1 --crs EPSG:7415 >/dev/null
    G ingest sfm "$las2" --name ahn3_2 --crs EPSG:7415 >/dev/null
    G lift >/dev/null
  fi
  sfcgal_available=$(psql_db geolift -c "SELECT count(*) FROM pg_available_extensions WHERE name = 'postgis_sfcgal'")
  [ "$sfcgal_available" = 1 ] || { echo "postgis_sfcgal is not available on this server" >&2; exit 1; }
  psql_db geolift -c "CREATE EXTENSION IF NOT EXISTS postgis_sfcgal"
  sfcgal_version=$(psql_db geolift -c "SELECT postgis_sfcgal_version()")
  # A rule file that lifts only the buildings (roof and base from the lidar, no terrain stitching).
  cat >"$work/buildings_only.yaml" <<'EOF'
stitch_threshold_m: 0.5
terrain_default_m: 0.0
point_sources: all
rules:
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof:
      - points: {cloud: classified, classes: [6], percentile: 50, min_points: 10}
      - default_m: 10.0
    base:
      - points: {cloud: classified, classes: [2, 9], percentile: 10, buffer_m: 3.0, min_points: 5}
    min_building_height_m: 1.0
  - name: rest
    match: {}
    lift: skip
EOF
  buildings_from="FROM features f JOIN labels l ON l.id = f.label_id JOIN meshes m ON m.feature_id = f.id WHERE l.name = 'building'"
  q_brief="SELECT count(*) FROM (SELECT ST_Extrude(f.geom, 0, 0, m.roof_height_m - m.base_height_m) AS solid $buildings_from) s"
  q_eval="SELECT sum(ST_NPoints(solid)) FROM (SELECT ST_Extrude(f.geom, 0, 0, m.roof_height_m - m.base_height_m) AS solid $buildings_from) s"
  q_store="CREATE TABLE bench_extrude AS SELECT f.id, ST_Extrude(ST_Force3D(f.geom, m.base_height_m), 0, 0, m.roof_height_m - m.base_height_m) AS solid $buildings_from"
  delft_extruded=$(psql_db geolift -c "SELECT count(*) $buildings_from")
  psql_db geolift -c "EXPLAIN (ANALYZE, VERBOSE, COSTS OFF) $q_brief" >"$work/explain_brief.txt"
  psql_db geolift -c "EXPLAIN (ANALYZE, VERBOSE, COSTS OFF) $q_eval" >"$work/explain_eval.txt"
  for ((i = 0; i < trials; i++)); do
    settle
    step b.lift_label G lift --label building --json
    json_seconds b.lift_label "$work/out.b.lift_label"
    settle
    step b.lift_only G lift --rules "$work/buildings_only.yaml" --label building --json
    json_seconds b.lift_only "$work/out.b.lift_only"
    settle
    step b.lift_label2 G lift --label building --json  # back to the default rules' heights
    settle
    psql_timed b.extrude_brief geolift "$q_brief"
    settle
    psql_timed b.extrude_eval geolift "$q_eval"
    psql_db geolift -c "DROP TABLE IF EXISTS bench_extrude"
    settle
    psql_timed b.extrude_store geolift "$q_store"
    psql_db geolift -c "DROP TABLE bench_extrude"
  done
  delft_brief_rows=$(head -1 "$work/out.b.extrude_brief")
fi

# --- 3. TU Delft campus x1, x10, x100 -------------------------------------------------------------
declare -A c_features c_stored c_sources
if [[ " $parts " == *" 3 "* ]]; then
  log "part 3: campus x${scales// /, x}, $trials trials"
  for s in $scales; do
    gpkg="$work/tudcampus_x$s.gpkg"
    campus_copies "$campus" "$s" "$gpkg"
    fresh_db "campus_x$s"
    G --db "$(db_url "campus_x$s")" init --crs EPSG:28992 >/dev/null
    settle
    step "c.ingest.x$s" G --db "$(db_url "campus_x$s")" ingest gis "$gpkg" --label building
    log "  x$s: $(ogrinfo -so -al "$gpkg" | sed -n 's/^Feature Count: //p') features ingested in $(med "c.ingest.x$s") s"
  done
  lz4=""  # (meshes are compressed by lz4 in the schema since version 4)
  if [[ " $scales " == *" 1 "* ]]; then
    psql_db campus_x1 -c "CREATE EXTENSION IF NOT EXISTS postgis_sfcgal"
    campus_from="FROM features f JOIN meshes m ON m.feature_id = f.id"
    qc_eval="SELECT sum(ST_NPoints(solid)) FROM (SELECT ST_Extrude(f.geom, 0, 0, m.roof_height_m - m.base_height_m) AS solid $campus_from) s"
    qc_store="CREATE TABLE bench_extrude AS SELECT f.id, ST_Extrude(ST_Force3D(f.geom, m.base_height_m), 0, 0, m.roof_height_m - m.base_height_m) AS solid $campus_from"
  fi
  for ((i = 0; i < trials; i++)); do
    for s in $scales ${lz4:+10_lz4}; do
      psql_db "campus_x$s" -c "TRUNCATE meshes"
      settle
      step "c.x$s" G --db "$(db_url "campus_x$s")" lift --json
      json_seconds "c.x$s" "$work/out.c.x$s"
    done
    if [[ " $scales " == *" 1 "* ]]; then
      settle
      psql_timed c.extrude_eval campus_x1 "$qc_eval"
      psql_db campus_x1 -c "DROP TABLE IF EXISTS bench_extrude"
      settle
      psql_timed c.extrude_store campus_x1 "$qc_store"
      psql_db campus_x1 -c "DROP TABLE bench_extrude"
    fi
  done
  for s in $scales ${lz4:+10_lz4}; do
    c_features[$s]=$(jq -r '.features' "$work/out.c.x$s")
    c_stored[$s]=$(jq -r '.stored' "$work/out.c.x$s")
    c_sources[$s]=$(jq -r '.height_sources | to_entries | map("\(.key) \(.value)") | join(", ")' "$work/out.c.x$s")
  done
fi

# --- profiles ----------------------------------------------------------------------------------
# BENCH_PROFILE=1: for each profiled command (on the databases above, after the timed trials):
#   NAME.functions.txt  the geolift process's CPU samples (perf --call-graph dwarf) by the innermost
#                       geolift function on the stack (its own code plus the library code it calls)
#   NAME.callees.txt    for the top functions, what they spend it in (own code, std::map, malloc...)
#   NAME.processes.txt  a second, system-wide run: the samples of geolift and the server by process/DSO
#   NAME.server.txt     the server's (postgres) hottest symbols in that run
if [ -n "${BENCH_PROFILE:-}" ]; then
  log "profiles (perf record -e cpu-clock)"
  prof="$work/profile"
  mkdir -p "$prof"
  cat >"$prof/by_function.awk" <<'AWK'
# perf script -F ip,sym (leaf first, samples separated by blank lines): each sample goes to the
# innermost geolift:: frame, else to the dynamic loader, else "other". With -v callees=PATTERN: for
# samples whose innermost geolift frame matches, what that frame called (the frame below it); with
# -v callers=PATTERN, the geolift function that called it.
function flush(   i, j, who) {
  if (n == 0) return
  for (i = 1; i <= n; i++) if (f[i] ~ /geolift::/) break
  if (callers != "") {
    if (i <= n && f[i] ~ callers) { for (j = i + 1; j <= n && f[j] !~ /geolift::/; j++) ; count(j <= n ? f[j] : "(none)") }
  } else if (callees != "") {
    if (i <= n && f[i] ~ callees) { who = (i == 1) ? "(own code)" : f[i - 1]; count(who) }
  } else if (i <= n) { count(f[i]) }
  else {
    for (i = 1; i <= n; i++) if (f[i] ~ /^_dl_|^dl_main/) break
    count(i <= n ? "(dynamic loader: process start)" : "(other: " f[n] ")")
  }
  n = 0
}
function count(who) { gsub(/\(anonymous namespace\)::/, "", who); sub(/^geolift::/, "", who); c[substr(who, 1, 150)]++; total++ }
/^$/ { flush(); next }
{ $1 = ""; sub(/^ /, ""); sub(/ \(inlined\)$/, ""); f[++n] = $0 }
END { flush(); for (w in c) printf "%6.1f%%  %s\n", 100 * c[w] / total, w | "sort -rn" }
AWK
  profile() {  # profile NAME CMD...
    local name=$1; shift
    settle
    perf record -q --call-graph dwarf,16384 -F 997 -e cpu-clock -o "$prof/$name.data" -- "$@" >/dev/null 2>>"$prof/perf.err"
    perf script -i "$prof/$name.data" -F ip,sym 2>/dev/null >"$prof/$name.stacks"
    awk -f "$prof/by_function.awk" "$prof/$name.stacks" | head -40 >"$prof/$name.functions.txt" || true
    : >"$prof/$name.callees.txt"
    for fn in 'lift::Lift$' 'lift::LiftProject$' 'lift::LoadModel$' 'lift::WriteCityJson$' 'HeightsIn$' 'IsClosedOutwardShell$'; do
      local out; out=$(awk -v callees="$fn" -f "$prof/by_function.awk" "$prof/$name.stacks" | head -12 || true)
      [ -n "$out" ] && printf '== %s\n%s\n\n' "$fn" "$out" >>"$prof/$name.callees.txt"
    done
    for fn in 'HeightsIn$'; do
      local out; out=$(awk -v callers="$fn" -f "$prof/by_function.awk" "$prof/$name.stacks" | head -8 || true)
      [ -n "$out" ] && printf '== callers of %s\n%s\n\n' "$fn" "$out" >>"$prof/$name.callees.txt"
    done
    rm -f "$prof/$name.stacks"
    settle
    perf record -q -a -F 999 -e cpu-clock -o "$prof/$name.all.data" -- "$@" >/dev/null 2>>"$prof/perf.err"
    perf report -i "$prof/$name.all.data" --comm geolift,postgres --sort comm,dso --stdio 2>/dev/null | grep -v '^#' | grep -v '^$' | head -25 >"$prof/$name.processes.txt" || true
    perf report -i "$prof/$name.all.data" --comm postgres --sort sym --percentage relative --stdio 2>/dev/null | grep -v '^#' | grep -v '^$' | head -30 >"$prof/$name.server.txt" || true
  }
  if [[ " $parts " == *" 1 "* || " $parts " == *" 2 "* ]]; then
    profile delft_lift "$geolift" -q lift
    profile delft_export "$geolift" -q export cityjson "$work/delft_profile.city.json"
    fresh_db prof_init
    profile delft_init "$geolift" -q --db "$(db_url prof_init)" init --crs EPSG:28992
  fi
  if [[ " $parts " == *" 3 "* && " $scales " == *" 10 "* ]]; then
    psql_db campus_x10 -c "TRUNCATE meshes"
    profile campus_x10_lift "$geolift" -q --db "$(db_url campus_x10)" lift
  fi
  log "profiles in $prof"
fi

pg_version=$(psql_admin -c "SHOW server_version")
postgis_version=$(psql_admin -c "SELECT default_version FROM pg_available_extensions WHERE name = 'postgis'")
G db stop >/dev/null

# --- report ------------------------------------------------------------------------------------
cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')
row() {  # row LABEL KEY: wall median | geolift CPU | server CPU
  printf '| %s | %s s | %s s | %s s |\n' "$1" "$(med "$2")" "$(med "$2.cpu")" "$(med "$2.srv")"
}
cat <<EOT

Machine: $(nproc) cores, $cpu; $(free -g | awk '/^Mem:/ {print $2}') GiB; PostgreSQL $pg_version, PostGIS $postgis_version from Debian, geolift's embedded cluster; date $(date -u +%F).
Command: bench/run_lift_bench.sh ${*:-} (geolift: $geolift; $trials trials; medians)
EOT
[ -z "${sfcgal_version:-}" ] || echo "postgis_sfcgal with SFCGAL $sfcgal_version."

if [[ " $parts " == *" 1 "* ]]; then
  cat <<EOT

Delft: $delft_features features ($delft_rules), $delft_points points -> $delft_buildings building solids, $delft_tris triangles.

| step | wall | geolift CPU | server CPU |
|---|---|---|---|
$(row '`geolift init --crs EPSG:28992` (server running; makes the project database from its template)' warm.init)
$(row '`geolift ingest gis` 12 BGT layers, one command' warm.gis)
$(row '`geolift ingest sfm ahn3_cropped_1.las --crs EPSG:7415`' warm.las1)
$(row '`geolift ingest sfm ahn3_cropped_2.las --crs EPSG:7415`' warm.las2)
$(row '`geolift lift`' warm.lift)
$(row '`geolift export cityjson`' warm.export)
$(row '**total, server running**' warm.total)
| CPU of the total, geolift + server (what the job needs without contention) | $(med warm.total.allcpu) s | | |
$(row '(process start alone: `geolift --version`, geolift-full through the front: init, ingest, build)' warm.version)
$(row '(process start alone: `geolift lift --help`, the front only: lift, export)' warm.front)
| lift phases (its --json): load / compute / store | $(med warm.lift.load) / $(med warm.lift.compute) / $(med warm.lift.store) s | | |
| \`geolift db start\` (stopped server, existing cluster; it also makes the project database) | $(med cold.start) s | | |
| total with the server start (same steps after it) | $(med cold.total_start) s | $(med cold.total.cpu) s | $(med cold.total.srv) s |
|   of which the steps after the start | $(med cold.total) s | | |
| first command in a new GEOLIFT_HOME (\`init\`: initdb, start, database, migrations) | $(med first.init) s | | |

The same job in one command, \`geolift build delft.city.json --crs EPSG:28992 --gis bgt_sqlite/*.sqlite --points ahn3_cropped_1.las ahn3_cropped_2.las --points-crs EPSG:7415\` (one transaction; the lift takes the points from memory as they are stored):

| \`geolift build\`, server running | wall | geolift CPU | server CPU |
|---|---|---|---|
$(row 'no project database before it (build makes it from the template)' build.new)
$(row 'into an empty project database' build.empty)
$(row 'again, on the project it built (layers and clouds swapped for the same)' build.again)

Steps of \`build\` into an empty project database (its --json \`seconds\`, medians): connect $(med build.empty.connect), init $(med build.empty.init), map $(med build.empty.gis), points $(med build.empty.points), lift $(med build.empty.lift) (compute $(med build.empty.lift.compute), store $(med build.empty.lift.store)), export $(med build.empty.export), commit $(med build.empty.commit); in the process $(med build.empty.total) s. With no database before it: connect (which makes it) $(med build.new.connect) s.

Against 3dfier's 1.3 s: \`geolift build\` $(med build.new) s = $(ratio 1.3 "$(med build.new)")x of 1.3 s with no project database before it, $(med build.empty) s = $(ratio 1.3 "$(med build.empty)")x into an empty one (CPU, geolift + server: $(awk -v a="$(med build.empty.cpu)" -v b="$(med build.empty.srv)" 'BEGIN {printf "%.3f", a + b}') s). Command by command: total (server running) $(med warm.total) s = $(ratio 1.3 "$(med warm.total)")x of 1.3 s (CPU $(med warm.total.allcpu) s = $(ratio 1.3 "$(med warm.total.allcpu)")x); with the server start $(med cold.total_start) s = $(ratio 1.3 "$(med cold.total_start)")x.
Triangles per lift (all trials): ${T[warm.lift.triangles]}${T[cold.lift.triangles]}${T[build.new.triangles]}${T[build.empty.triangles]}
EOT
fi
if [[ " $parts " == *" 2 "* ]]; then
  cat <<EOT

Delft buildings ($delft_extruded footprints), same database:

| job | wall (process) | query (\\timing) | geolift CPU | server CPU |
|---|---|---|---|---|
| \`geolift lift --label building\` (default rules: all features lifted, buildings stored) | $(med b.lift_label) s | load/compute/store $(med b.lift_label.load) / $(med b.lift_label.compute) / $(med b.lift_label.store) s | $(med b.lift_label.cpu) s | $(med b.lift_label.srv) s |
| \`geolift lift --rules buildings_only.yaml --label building\` | $(med b.lift_only) s | $(med b.lift_only.load) / $(med b.lift_only.compute) / $(med b.lift_only.store) s | $(med b.lift_only.cpu) s | $(med b.lift_only.srv) s |
| psql \`SELECT count(*) FROM (SELECT ST_Extrude(geom, 0, 0, h) ...) s\` (as written; result $delft_brief_rows) | $(med b.extrude_brief) s | $(med b.extrude_brief.q) s | | $(med b.extrude_brief.srv) s |
| psql \`SELECT sum(ST_NPoints(ST_Extrude(geom, 0, 0, h)))\` (forces the extrusion) | $(med b.extrude_eval) s | $(med b.extrude_eval.q) s | | $(med b.extrude_eval.srv) s |
| psql \`CREATE TABLE AS SELECT ST_Extrude(ST_Force3D(geom, base), 0, 0, h)\` (placed and stored) | $(med b.extrude_store) s | $(med b.extrude_store.q) s | | $(med b.extrude_store.srv) s |

ST_Extrude (forced) / geolift lift --label building: $(ratio "$(med b.lift_label)" "$(med b.extrude_eval.q)")x by query time; buildings-only rules $(ratio "$(med b.lift_only)" "$(med b.extrude_eval.q)")x.
EOT
fi
if [[ " $parts " == *" 3 "* ]]; then
  echo
  echo "TU Delft campus, \`geolift --db URL lift\` (default rules) after \`TRUNCATE meshes\`:"
  echo
  echo "| copies | features | meshes stored | wall | per feature | load / compute / store | geolift CPU | server CPU | wall / x1 |"
  echo "|---|---|---|---|---|---|---|---|---|"
  first=${scales%% *}
  for s in $scales ${lz4:+10_lz4}; do
    w=$(med "c.x$s")
    echo "| x$s | ${c_features[$s]} | ${c_stored[$s]} | $w s | $(awk -v t="$w" -v n="${c_features[$s]}" 'BEGIN {printf "%.1f", t / n * 1e6}') us | $(med "c.x$s.load") / $(med "c.x$s.compute") / $(med "c.x$s.store") s | $(med "c.x$s.cpu") s | $(med "c.x$s.srv") s | $(ratio "$(med "c.x$first")" "$w")x |"
  done
  if [[ " $scales " == *" 1 "* ]]; then
    echo "| x1 ST_Extrude, \`sum(ST_NPoints(ST_Extrude(geom, 0, 0, h)))\` | ${c_features[1]} | - | $(med c.extrude_eval) s (query $(med c.extrude_eval.q) s) | $(awk -v t="$(med c.extrude_eval.q)" -v n="${c_features[1]}" 'BEGIN {printf "%.1f", t / n * 1e6}') us | | | $(med c.extrude_eval.srv) s | |"
    echo "| x1 ST_Extrude placed + CREATE TABLE AS | ${c_features[1]} | ${c_features[1]} | $(med c.extrude_store) s (query $(med c.extrude_store.q) s) | $(awk -v t="$(med c.extrude_store.q)" -v n="${c_features[1]}" 'BEGIN {printf "%.1f", t / n * 1e6}') us | | | $(med c.extrude_store.srv) s | |"
  fi
  echo
  [ -z "$lz4" ] || echo "x10_lz4: the x10 database with \`ALTER TABLE meshes ALTER COLUMN geom SET COMPRESSION lz4\` (a what-if, not geolift's schema)."
  echo "Height sources (x$first): ${c_sources[$first]}. Ingest (\`geolift ingest gis tudcampus_xN.gpkg --label building\`, once, not timed above):$(for s in $scales; do printf ' x%s %s s;' "$s" "$(med "c.ingest.x$s")"; done)"
fi
echo
echo "All trials (seconds):" >&2
for k in $(printf '%s\n' "${!T[@]}" | sort); do echo "  $k: ${T[$k]}" >&2; done
