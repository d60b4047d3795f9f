#!/usr/bin/env bash
# A dh sweep as a Slurm job array: one shard per array task, then a merge job that starts
# when every task has succeeded.
#
# Usage:
#   deploy/slurm/sweep-array.sh SHARDS OUTDIR SWEEP-ARGUMENTS...
#
# Example (a 41 x 8 grid in 8 shards):
#   deploy/slurm/sweep-array.sh 8 /shared/sweeps/robust paper-250kg \
#       --vary plant.mass=200:600:41 --vary plant.bulk_modulus=7e8:1.4e9:8
#
# Submits
#   1. an array job `dh-sweep` of SHARDS tasks (--array=1-SHARDS); task K runs
#        dh -q -j CPUS sweep SWEEP-ARGUMENTS --shard K/SHARDS --out OUTDIR/shard-K
#   2. a job `dh-merge` with --dependency=afterok on the array (and --kill-on-invalid-dep,
#      so that it is cancelled if a task fails), which runs
#        dh -q merge OUTDIR/shard-1 ... OUTDIR/shard-SHARDS --out OUTDIR/sweep
# and prints the two job ids. Logs go to OUTDIR/logs/. OUTDIR must be on a file system that
# every node sees; it must not hold the files of an earlier submission.
#
# A shard some of whose runs failed (dh exits 1 after writing its files; the rows hold the
# errors) counts as a success here, so that the merge runs; the merge then exits 1 too. Bad
# input (dh exits 2) fails every task alike, and the merge is cancelled.
#
# Environment:
#   DH            the dh binary (default: `dh` on PATH); the same path on every node
#   CPUS          threads per shard: sbatch --cpus-per-task and dh -j (default 1)
#   MAX_PARALLEL  at most this many tasks at once (the array's %M; default: no limit)
#   SBATCH_ARGS   more sbatch options for both jobs, e.g. "--partition=short --time=2:00:00"
set -euo pipefail

dh=${DH:-dh}

case "${1:-}" in
--task)
    # Inside an array task: run shard SLURM_ARRAY_TASK_ID.
    shift
    shards=$1 out=$2
    shift 2
    k=${SLURM_ARRAY_TASK_ID:?--task runs inside a Slurm array task}
    rc=0
    "$dh" -q -j "${SLURM_CPUS_PER_TASK:-1}" sweep "$@" --shard "$k/$shards" \
        --out "$out/shard-$k" || rc=$?
    if [ "$rc" -eq 1 ] && [ -f "$out/shard-$k/sweep.json" ]; then
        echo "shard $k/$shards: some runs failed, see the error column of $out/shard-$k/sweep.csv" >&2
        rc=0
    fi
    exit "$rc"
    ;;
--merge)
    shift
    shards=$1 out=$2
    dirs=()
    for k in $(seq 1 "$shards"); do dirs+=("$out/shard-$k"); done
    exec "$dh" -q merge "${dirs[@]}" --out "$out/sweep"
    ;;
esac

if [ $# -lt 3 ]; then
    sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2
    exit 2
fi
shards=$1 out=$2
shift 2
case "$shards" in
'' | *[!0-9]* | 0*)
    echo "error: SHARDS must be a whole number >= 1, not \`$shards\`" >&2
    exit 2
    ;;
esac
if [ -e "$out" ] && [ -n "$(ls -A "$out" 2>/dev/null)" ]; then
    echo "error: OUTDIR \`$out\` is not empty: give each submission its own directory" >&2
    exit 2
fi
mkdir -p "$out/logs"
out=$(cd "$out" && pwd)
case "$dh" in */*) dh=$(cd "$(dirname "$dh")" && pwd)/$(basename "$dh") ;; esac
export DH=$dh
cpus=${CPUS:-1}
script=$(cd "$(dirname "$0")" && pwd)/$(basename "$0")
read -r -a extra <<<"${SBATCH_ARGS:-}"

array="1-$shards${MAX_PARALLEL:+%$MAX_PARALLEL}"
sweep_job=$(sbatch --parsable "${extra[@]}" --job-name=dh-sweep --array="$array" \
    --cpus-per-task="$cpus" --output="$out/logs/shard-%a.log" \
    "$script" --task "$shards" "$out" "$@")
sweep_job=${sweep_job%%;*}
merge_job=$(sbatch --parsable "${extra[@]}" --job-name=dh-merge \
    --dependency="afterok:$sweep_job" --kill-on-invalid-dep=yes \
    --output="$out/logs/merge.log" \
    "$script" --merge "$shards" "$out")
merge_job=${merge_job%%;*}
echo "submitted: sweep array $sweep_job ($shards shards), merge $merge_job -> $out/sweep"
