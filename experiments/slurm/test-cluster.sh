#!/usr/bin/env bash
# Tests experiments/slurm/sweep.sbatch on a real one-node Slurm cluster brought up on this
# machine, against the same sweep run locally:
#
#   experiments/slurm/test-cluster.sh QUALNAV_BINARY SWEEP_FILE
#
# 1. installs Debian's slurm-wlm and munge when missing (needs root and apt);
# 2. starts a private munged (own key and socket) and a one-node cluster (slurmctld and
#    slurmd as root, a generated slurm.conf: no accounting, no cgroups), everything under
#    $QUALNAV_SLURM_TEST_DIR (default /tmp/qualnav-slurm-test), on free ports;
# 3. plans the sweep (--quick, at least 6 runs), submits sweep.sbatch as an array job of
#    ceil(runs/2) tasks with 2 runs each, at most 2 at once, waits, collects;
# 4. runs the same sweep locally (--jobs 2) and checks that both runs.csv agree in every
#    column but the last (wall_s).
#
# Exits 0 only when all of that passed. On exit, also on failure and on SIGTERM/SIGINT
# (e.g. from `timeout`), it cancels its job, stops the daemons it started (by their
# pidfiles), kills what is left of their jobs and removes its directory; on failure it
# first prints the daemons' and the tasks' logs. A previous run's leftovers (it died
# without cleaning up) are found through the same pidfiles and stopped at the start.
#
# Environment: QUALNAV_SLURM_TEST_DIR (working directory, removed on exit),
# QUALNAV_SLURM_TEST_TIMEOUT (seconds for the array job and for the local sweep, each;
# default 1800), QUALNAV_SLURM_TEST_KEEP=1 (keep the directory; the daemons still stop).
set -euo pipefail

log() { printf '[%s +%4ss] %s\n' "$(date -u +%H:%M:%S)" "$SECONDS" "$*"; }
die() {
  log "FAIL: $*" >&2
  exit 1
}

if [ $# -ne 2 ]; then
  echo "usage: $0 QUALNAV_BINARY SWEEP_FILE" >&2
  exit 64
fi
[ "$(id -u)" = 0 ] || die "must run as root (installs packages, runs slurmctld/slurmd as root)"
[ -f "$1" ] && [ -x "$1" ] || die "not an executable file: $1"
[ -f "$2" ] || die "no such sweep file: $2"
qualnav=$(realpath "$1")
sweep=$(realpath "$2")
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
sbatch_script=$here/sweep.sbatch
[ -f "$sbatch_script" ] || die "missing $sbatch_script"

base=${QUALNAV_SLURM_TEST_DIR:-/tmp/qualnav-slurm-test}
[[ $base == /?* ]] || die "QUALNAV_SLURM_TEST_DIR must be an absolute path below /"
base=${base%/}
timeout_s=${QUALNAV_SLURM_TEST_TIMEOUT:-1800}
[[ $timeout_s =~ ^[1-9][0-9]*$ ]] || die "QUALNAV_SLURM_TEST_TIMEOUT must be a number of seconds"
k=2           # runs per array task
m=2           # array tasks at once (the node has 2 CPUs, each task asks for 1)
min_runs=6
conf=$base/slurm.conf
work=$base/work
node=$(hostname -s)

# The one run at a time per machine: a lock beside $base (which is removed). Daemons are
# started with fd 9 closed so that they never hold it.
lock=$base.lock
exec 9>"$lock"
flock -n 9 || die "another $0 holds $lock"

# sl runs a command against the test cluster. Every process this test starts that may
# outlive it carries QUALNAV_SLURM_TEST=$base (daemons, the jobs' processes, the local
# sweep) or SLURM_CONF=$conf (slurmstepd, which slurmd starts with a bare environment) in
# its environment, for kill_leftovers.
mark="QUALNAV_SLURM_TEST=$base"
sl() { env "$mark" SLURM_CONF="$conf" "$@"; }

# Stops the daemons whose pidfiles are given, those alive with a command line naming $base.
stop_pidfiles() {
  local f pid i pids=()
  for f in "$@"; do
    [ -f "$f" ] || continue
    pid=$(cat "$f" 2>/dev/null) || continue
    [[ $pid =~ ^[0-9]+$ ]] || continue
    if { tr '\0' ' ' <"/proc/$pid/cmdline"; } 2>/dev/null | grep -qF "$base"; then
      log "stopping $({ tr '\0' ' ' <"/proc/$pid/cmdline"; } 2>/dev/null || true)(pid $pid)"
      kill -TERM "$pid" 2>/dev/null || true
      pids+=("$pid")
    fi
  done
  for pid in "${pids[@]}"; do
    for ((i = 0; i < 100; i++)); do
      [ -d "/proc/$pid" ] || break
      sleep 0.1
    done
    if [ -d "/proc/$pid" ]; then
      log "pid $pid still alive 10 s after SIGTERM: SIGKILL"
      kill -KILL "$pid" 2>/dev/null || true
    fi
  done
  return 0
}

# Kills every process left with $mark or SLURM_CONF=$conf in its environment.
kill_leftovers() {
  local p pid sig found
  for sig in TERM KILL; do
    found=0
    for p in /proc/[0-9]*; do
      pid=${p#/proc/}
      [ "$pid" != $$ ] || continue
      if { tr '\0' '\n' <"$p/environ"; } 2>/dev/null | grep -qxF -e "$mark" -e "SLURM_CONF=$conf"; then
        log "SIG$sig to leftover pid $pid: $({ tr '\0' ' ' <"$p/cmdline"; } 2>/dev/null || true)"
        kill "-$sig" "$pid" 2>/dev/null || true
        found=1
      fi
    done
    if [ "$found" = 0 ]; then break; fi
    sleep 2
  done
  return 0
}

stop_everything() {
  local i
  if [ -n "${jobid:-}" ] && [ -f "$base/slurmctld.pid" ]; then
    if [ -n "$(sl squeue -h -j "$jobid" -o %i 2>/dev/null)" ]; then
      log "cancelling job $jobid"
      sl scancel "$jobid" 2>/dev/null || true
      for ((i = 0; i < 30; i++)); do
        [ -z "$(sl squeue -h -j "$jobid" -o %i 2>/dev/null)" ] && break
        sleep 1
      done
    fi
  fi
  if [ -n "${local_pid:-}" ] && [ -d "/proc/$local_pid" ]; then
    log "stopping the local sweep (process group $local_pid)"
    kill -TERM -- "-$local_pid" 2>/dev/null || true
    sleep 2
    kill -KILL -- "-$local_pid" 2>/dev/null || true
  fi
  stop_pidfiles "$base/slurmd.pid" "$base/slurmctld.pid" "$base/munge/munged.pid"
  kill_leftovers
}

show_logs() {
  local f
  echo "----- scontrol show job ${jobid:-} -----"
  [ -n "${jobid:-}" ] && sl scontrol show job "$jobid" 2>&1 || true
  echo "----- sinfo -R -----"
  sl sinfo -R 2>&1 || true
  for f in "$base/log/slurmctld.log" "$base/log/slurmd.log" "$base/munge/munged.log" \
    "$work"/cluster/logs/* "$base"/*.out; do
    [ -f "$f" ] || continue
    echo "----- $f (last 200 lines) -----"
    tail -n 200 "$f"
  done
  echo "----- end of logs -----"
}

cleanup() {
  local rc=$?
  trap '' TERM INT
  trap - EXIT
  if [ "$rc" != 0 ]; then
    log "failed (exit status $rc); logs follow"
    show_logs >&2 || true
  fi
  log "cleaning up"
  stop_everything || true
  if [ -n "${policy_rc_created:-}" ]; then rm -f /usr/sbin/policy-rc.d; fi
  if [ "${QUALNAV_SLURM_TEST_KEEP:-0}" = 1 ]; then
    log "kept $base"
  else
    rm -rf "$base"
  fi
  if [ "$rc" = 0 ]; then log "PASS"; else log "FAIL (exit status $rc)"; fi
  exit "$rc"
}
trap cleanup EXIT
trap 'log "SIGTERM"; exit 143' TERM
trap 'log "SIGINT"; exit 130' INT

# Runs a command in its own process group in the background and waits, so that a signal
# to this script is handled at once and the trap can stop the whole group.
run_waiting() {
  env "$mark" setsid "$@" 9>&- &
  local_pid=$!
  local rc=0
  wait "$local_pid" || rc=$?
  local_pid=
  return "$rc"
}

log "qualnav $qualnav, sweep $sweep, directory $base, host $node"

# ---- packages
missing=()
for p in slurm-wlm slurmctld slurmd slurm-client munge; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "apt-get install slurm-wlm munge (missing: ${missing[*]})"
  export DEBIAN_FRONTEND=noninteractive
  # Keep the packages' scripts from starting the system's munge/slurm services.
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d
    chmod +x /usr/sbin/policy-rc.d
    policy_rc_created=1
  fi
  apt-get update -q
  apt-get install -y -q --no-install-recommends slurm-wlm munge
  if [ -n "${policy_rc_created:-}" ]; then
    rm -f /usr/sbin/policy-rc.d
    policy_rc_created=
  fi
fi
for c in munged mungekey munge unmunge slurmctld slurmd sinfo squeue sbatch scontrol scancel; do
  command -v "$c" >/dev/null || die "$c not found after installing slurm-wlm and munge"
done
log "$(slurmctld -V), $(munged -V 2>&1 | head -n 1 || true)"

# ---- a previous run's leftovers
if [ -e "$base" ]; then
  [ -e "$base/slurm.conf" ] || [ -d "$base/munge" ] || [ -z "$(ls -A "$base")" ] ||
    die "$base exists and is not this test's directory: remove it or set QUALNAV_SLURM_TEST_DIR"
  log "stopping what an earlier run left in $base"
fi
stop_everything
rm -rf "$base"

# ---- munge
mkdir -p "$base"/{munge,state,spool,log} "$work"
chmod 755 "$base" "$base/munge" # munged wants its socket's directory searchable by all
log "starting munged"
mungekey --create --keyfile="$base/munge/munge.key"
chmod 600 "$base/munge/munge.key"
sl munged --socket="$base/munge/munge.sock" --key-file="$base/munge/munge.key" \
  --pid-file="$base/munge/munged.pid" --log-file="$base/munge/munged.log" \
  --seed-file="$base/munge/munged.seed" 9>&-
munge --socket="$base/munge/munge.sock" -n | unmunge --socket="$base/munge/munge.sock" >/dev/null ||
  die "munge credential round trip failed"

# ---- slurm.conf
port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
port=6817
while ! { port_free "$port" && port_free "$((port + 1))"; }; do
  port=$((port + 2))
  [ "$port" -lt 6917 ] || die "no two free ports in 6817..6917"
done
mem_mb=$(awk '/^MemTotal:/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)
cat >"$conf" <<EOF
ClusterName=qualnavtest
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$base/munge/munge.sock
StateSaveLocation=$base/state
SlurmdSpoolDir=$base/spool
SlurmctldPidFile=$base/slurmctld.pid
SlurmdPidFile=$base/slurmd.pid
SlurmctldLogFile=$base/log/slurmctld.log
SlurmdLogFile=$base/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
MinJobAge=$((timeout_s + 600))
KillWait=5
NodeName=$node NodeAddr=127.0.0.1 CPUs=2 RealMemory=$mem_mb State=UNKNOWN
PartitionName=test Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
log "slurm.conf: ports $port/$((port + 1)), node $node CPUs=2 RealMemory=$mem_mb"

# ---- daemons
wait_pidfile() {
  local i
  for ((i = 0; i < 100; i++)); do
    [ -s "$1" ] && [ -d "/proc/$(cat "$1")" ] && return 0
    sleep 0.1
  done
  die "$2 did not start (no live pid in $1)"
}
log "starting slurmctld"
sl slurmctld -f "$conf" 9>&-
wait_pidfile "$base/slurmctld.pid" slurmctld
log "starting slurmd"
sl slurmd -f "$conf" 9>&-
wait_pidfile "$base/slurmd.pid" slurmd
state=
for ((i = 0; i < 60; i++)); do
  state=$(sl sinfo -h -n "$node" -o %T 2>/dev/null || true)
  case $state in
    idle) break ;;
    drain* | down* | fail*) die "node $node is $state: $(sl sinfo -h -R 2>&1)" ;;
  esac
  sleep 1
done
[ "$state" = idle ] || die "node $node not idle after 60 s (state '$state')"
log "cluster up: node $node idle"

# ---- the sweep on the cluster
log "qualnav sweep plan $sweep --out $work/cluster --quick"
plan_out=$("$qualnav" sweep plan "$sweep" --out "$work/cluster" --quick) ||
  die "sweep plan failed: $plan_out"
printf '%s\n' "$plan_out"
runs=$(printf '%s\n' "$plan_out" | grep -oE '\b[0-9]+ runs?\b' | head -n 1 | cut -d' ' -f1 || true)
if [ -z "$runs" ] && command -v jq >/dev/null; then
  runs=$(jq 'if type == "array" then length else (.runs | length) end' "$work/cluster/plan.json" 2>/dev/null || true)
fi
[[ $runs =~ ^[0-9]+$ ]] || die "cannot tell the number of runs from sweep plan's output"
[ "$runs" -ge "$min_runs" ] || die "the sweep has $runs runs; this test needs at least $min_runs"
tasks=$(((runs + k - 1) / k))
mkdir -p "$work/cluster/logs"
log "submitting $tasks array tasks ($runs runs, $k per task, at most $m at once)"
# Submitted from the caller's directory, where plan and the local sweep run too: the
# tasks start there.
jobid=$(QUALNAV=$qualnav sl sbatch --parsable --array="0-$((tasks - 1))%$m" \
  --cpus-per-task=1 --output="$work/cluster/logs/slurm-%A_%a.out" \
  "$sbatch_script" "$work/cluster" "$k" 9>&-)
jobid=${jobid%%;*}
log "job $jobid submitted"
deadline=$((SECONDS + timeout_s))
last_report=
while :; do
  queue=$(sl squeue -h -j "$jobid" -o %T 2>/dev/null | sort | uniq -c | awk '{ printf "%s %s, ", $1, $2 }')
  [ -n "$queue" ] || break
  [ "$SECONDS" -lt "$deadline" ] || die "job $jobid not finished after $timeout_s s"
  if [ "$queue" != "$last_report" ]; then
    log "job $jobid: ${queue%, }"
    last_report=$queue
  fi
  sleep 1
done
log "job $jobid finished"
task_states=$(sl scontrol -o show job "$jobid" | awk '{
  for (i = 1; i <= NF; i++) if ($i ~ /^(ArrayTaskId|JobState|ExitCode)=/) printf "%s ", $i
  print "" }')
printf '%s\n' "$task_states"
completed=$(printf '%s\n' "$task_states" | grep -c 'JobState=COMPLETED ' || true)
if [ "$completed" != "$tasks" ]; then
  log "qualnav sweep collect $work/cluster (to name the missing runs)"
  run_waiting "$qualnav" sweep collect "$work/cluster" || true
  die "$completed of $tasks array tasks completed"
fi
log "qualnav sweep collect $work/cluster"
run_waiting "$qualnav" sweep collect "$work/cluster" || die "sweep collect (cluster) failed"

# ---- the same sweep locally
log "qualnav sweep $sweep --out $work/local --quick --jobs 2"
run_waiting timeout "$timeout_s" "$qualnav" sweep "$sweep" --out "$work/local" --quick --jobs 2 ||
  die "local sweep failed"

# ---- compare
log "comparing runs.csv (all columns but the last, wall_s)"
for d in cluster local; do
  [ -f "$work/$d/runs.csv" ] || die "no $work/$d/runs.csv"
  head -n 1 "$work/$d/runs.csv" | grep -qE ',wall_s\r?$' ||
    die "$d runs.csv: the header's last column is not wall_s: $(head -n 1 "$work/$d/runs.csv")"
  sed -E 's/,[^,]*$//' "$work/$d/runs.csv" >"$work/$d.cmp"
  rows=$(awk 'END { print NR - 1 }' "$work/$d.cmp")
  [ "$rows" = "$runs" ] || die "$d runs.csv has $rows rows, expected $runs"
done
if ! diff -u "$work/cluster.cmp" "$work/local.cmp" >"$work/runs.diff"; then
  cat "$work/runs.diff" >&2
  die "runs.csv differs between the cluster and the local sweep (diff above, wall_s dropped)"
fi
log "cluster and local runs.csv agree ($runs runs, $tasks array tasks)"
