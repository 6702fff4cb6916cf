#!/usr/bin/env bash
# Starts a one-node Slurm cluster on this machine for the tests (Debian slurm-wlm and munge; needs
# root): a munged with a key of its own, slurmctld and slurmd, configured by a slurm.conf written
# into STATE_DIR (default /tmp/geolift-slurm). Safe to run again: what runs is left running.
# Prints the slurm.conf path on its last line; give it to the Slurm commands as SLURM_CONF.
#   tests/support/start_slurm.sh [STATE_DIR]
#   tests/support/start_slurm.sh --stop [STATE_DIR]
set -euo pipefail

stop=0
if [ "${1:-}" = "--stop" ]; then stop=1; shift; fi
dir=${1:-/tmp/geolift-slurm}
conf=$dir/slurm.conf
export SLURM_CONF=$conf

stop_pid() {  # the daemon whose pid file is $1, if it runs; waits (up to 20 s) until it has gone,
  # so that a start right after a stop starts new daemons instead of finding the old ones' pids
  if [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; then
    local pid
    pid=$(cat "$1")
    kill "$pid"
    for _ in $(seq 1 200); do kill -0 "$pid" 2>/dev/null || return 0; sleep 0.1; done
  fi
}
if [ $stop = 1 ]; then
  stop_pid "$dir/slurmd.pid"; stop_pid "$dir/slurmctld.pid"; stop_pid "$dir/munged.pid"
  exit 0
fi

for tool in munged mungekey slurmctld slurmd sinfo scontrol; do
  command -v $tool >/dev/null || { echo "start_slurm: $tool is missing (apt-get install slurm-wlm munge)" >&2; exit 1; }
done
[ "$(id -u)" -eq 0 ] || { echo "start_slurm: slurmd must run as root" >&2; exit 1; }

mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
chmod 700 "$dir/munge"
host=$(hostname -s)
cpus=$(nproc)
memory_mb=$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)

# munge: a key of this cluster's own, a socket in the state folder.
socket=$dir/munge/munge.socket
[ -s "$dir/munge/munge.key" ] || mungekey --create --keyfile="$dir/munge/munge.key"
chmod 400 "$dir/munge/munge.key"
if ! { [ -s "$dir/munged.pid" ] && kill -0 "$(cat "$dir/munged.pid")" 2>/dev/null; }; then
  munged --force --key-file="$dir/munge/munge.key" --socket="$socket" \
         --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/seed"
fi

cat > "$conf.new" <<CONF
# A one-node cluster for geolift's tests (tests/support/start_slurm.sh).
ClusterName=geolift-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmdTimeout=60
InactiveLimit=0
KillWait=5
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory_mb State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
CONF
if ! cmp -s "$conf.new" "$conf"; then mv "$conf.new" "$conf"; else rm "$conf.new"; fi

running() { [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }
running "$dir/slurmctld.pid" || slurmctld -f "$conf"
running "$dir/slurmd.pid" || slurmd -f "$conf"

# Ready when the node takes jobs.
for _ in $(seq 1 60); do
  state=$(sinfo -h -N -o '%T' 2>/dev/null | head -n 1 || true)
  case "$state" in
    idle*|mixed*|allocated*) echo "$conf"; exit 0 ;;
    down*|drain*) scontrol update nodename="$host" state=resume 2>/dev/null || true ;;
  esac
  sleep 1
done
echo "start_slurm: the node did not come up (state '${state:-none}'); see $dir/slurmctld.log and $dir/slurmd.log" >&2
exit 1
