#!/bin/bash
#SBATCH --job-name=qualnav-sweep
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
#SBATCH --output=qualnav-sweep-%A_%a.out
#
# Runs a planned `qualnav sweep` as a Slurm array job: array task t runs the sweep's runs
# t*K .. t*K+K-1 (`qualnav sweep run DIR --count K` reads the task id from
# SLURM_ARRAY_TASK_ID and skips runs that are already finished).
#
#   qualnav sweep plan SWEEP.toml --out DIR      # writes DIR/plan.json, prints the run
#                                                # count and the exact sbatch line
#   mkdir -p DIR/logs
#   QUALNAV=/path/to/release/qualnav \
#     sbatch --array=0-$((T-1))%M --output=DIR/logs/slurm-%A_%a.out \
#     experiments/slurm/sweep.sbatch DIR [K]
#   squeue --me                                  # watch
#   qualnav sweep collect DIR                    # afterwards: runs.csv, summary.md, plots;
#                                                # a non-zero exit names missing/failed runs
#
# T = ceil(runs / K) array tasks. K (runs per task, default 1): raise it when one run is
# short next to the scheduler's overhead (a run of under a minute or so), or to keep the
# largest task id, T-1, below the cluster's MaxArraySize (default 1001; `scontrol show
# config | grep MaxArraySize`); then give the task K times one run's --time. M (the %M after the range) caps how many
# tasks run at once: keep it to what the cluster's fair-share expects of you.
#
# DIR must be on a filesystem shared by the submitting host and the compute nodes, at the
# same path. The tasks start in the submission directory: submit from the directory you
# ran `plan` in (a relative DIR, and any relative path the sweep uses, resolve there). sbatch passes your environment to the tasks, so QUALNAV set at submission
# reaches them (unless the site sets SBATCH_EXPORT=NONE); without it, `qualnav` must be
# on the nodes' PATH.
#
# The #SBATCH lines above are defaults; options on the sbatch command line override them.
# They cannot name DIR, so the default --output is a file per task in the submission
# directory: pass --output=DIR/logs/slurm-%A_%a.out (DIR/logs must exist before the
# tasks start, or Slurm cannot open the file and the task fails without a log).
# Also override --time (per task, K runs), --cpus-per-task, --partition, --account as
# the cluster needs.
#
# Rerun the missing or failed runs that `collect` names (it prints the command) with K=1,
# where the task ids are the run indices, whatever K the first submission used:
#   sbatch --array=3,7,12 --output=DIR/logs/slurm-%A_%a.out experiments/slurm/sweep.sbatch DIR 1
set -euo pipefail

usage() {
  cat >&2 <<'EOF'
usage: sbatch --array=0-<T-1>[%M] [--output=DIR/logs/slurm-%A_%a.out] \
         experiments/slurm/sweep.sbatch DIR [K]
  DIR  a directory written by `qualnav sweep plan SWEEP.toml --out DIR` (holds plan.json)
  K    runs per array task (default 1); T = ceil(runs / K)
  QUALNAV=/path/to/qualnav selects the binary (default: qualnav on PATH)
EOF
  exit 64
}
die() {
  echo "sweep.sbatch: error: $*" >&2
  exit 64
}

[ $# -ge 1 ] && [ $# -le 2 ] || usage
dir=$1
k=${2:-1}
[[ $k =~ ^[1-9][0-9]*$ ]] || die "K must be a positive integer, not '$k'"
[ -f "$dir/plan.json" ] || die "$dir/plan.json not found: run 'qualnav sweep plan SWEEP.toml --out $dir' first (DIR must be on a shared filesystem)"
[ -n "${SLURM_ARRAY_TASK_ID:-}" ] || die "SLURM_ARRAY_TASK_ID is not set: submit as an array job (sbatch --array=...), or run 'qualnav sweep run $dir --index I --count K' directly"
qualnav=${QUALNAV:-qualnav}
qualnav_path=$(command -v "$qualnav") || die "'$qualnav' not found on $(hostname): set QUALNAV=/path/to/qualnav when submitting"

first=$((SLURM_ARRAY_TASK_ID * k))
echo "qualnav sweep: host $(hostname), job ${SLURM_ARRAY_JOB_ID:-?}_${SLURM_ARRAY_TASK_ID}," \
  "runs $first..$((first + k - 1)) of $(cd "$dir" && pwd), start $(date -u +%FT%TZ)"
echo "qualnav sweep: binary $qualnav_path ($("$qualnav" --version 2>/dev/null || echo "no --version"))"
exec "$qualnav" sweep run "$dir" --count "$k"
