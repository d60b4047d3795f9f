#!/usr/bin/env bash
# A dh sweep as a Slurm job array: one shard per array task, then a merge job that starts
# when every task has succeeded.
#
# Usage:
#   deploy/slurm/sweep-array.sh SHARDS OUTDIR SWEEP-ARGUMENTS...
#   deploy/slurm/sweep-array.sh --status OUTDIR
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
# and prints the two job ids. SWEEP-ARGUMENTS must not hold --out or --shard, in any spelling
# dh takes (--out=DIR, -o DIR, -oDIR, -qo DIR, --shard=K/N): the script sets both (exit 2,
# nothing submitted). Before submitting it checks SWEEP-ARGUMENTS with DH
# on this host, as every shard would (bad input: dh's message, exit 2, nothing submitted). Logs go to
# OUTDIR/logs/ (appended to on a resubmission); once sbatch has accepted the jobs, the
# submission is recorded in OUTDIR/submission and the job ids in OUTDIR/logs/jobs (a
# rejected submission leaves OUTDIR as it was; exit 1). OUTDIR must be on a file system
# that every node sees.
#
# Resuming: a shard writes its files only when it has finished (a task killed at its time
# limit, cancelled or lost with its node keeps nothing of its runs), and the merge is then
# cancelled. Run the same command again, with the same SHARDS, OUTDIR and arguments: it
# submits only the shards without a finished OUTDIR/shard-K/sweep.json, then the merge (or
# the merge alone). Refused: an OUTDIR of another submission (other SHARDS or arguments),
# not made by this script, or with jobs of its own still pending or running; an OUTDIR
# whose OUTDIR/sweep is already merged is left alone. Size the shards so that one fits its
# time limit with room to spare (see docs/cli.md, "On a cluster").
#
# --status OUTDIR prints which shards are finished, whether the merge is, and which of the
# submission's jobs are still in the queue; it exits 1 if squeue failed (the queue could not
# be read, e.g. no controller answers), and a resumption is then refused (exit 1) too.
#
# A shard some of whose runs failed (dh exits 1 after writing its files; the rows hold the
# errors) counts as a success here, so that the merge runs; the merge then exits 1 too (job
# state FAILED, exit code 1, with OUTDIR/sweep written). Bad input (dh exits 2) fails every
# task alike, and the merge is cancelled.
#
# The jobs run this script as `--task SHARDS OUTDIR SWEEP-ARGUMENTS...` (an array task: shard
# SLURM_ARRAY_TASK_ID) and `--merge SHARDS OUTDIR`; these are not meant to be run by hand.
#
# Environment:
#   DH            the dh binary (default: `dh` on PATH); the same path on every node and
#                 on this host (the arguments are checked here first)
#   CPUS          threads per shard: sbatch --cpus-per-task and dh -j (default 1)
#   MAX_PARALLEL  at most this many tasks at once (the array's %M; default: no limit)
#   SBATCH_ARGS   more sbatch options for both jobs, e.g. "--partition=short --time=2:00:00"
set -euo pipefail

dh=${DH:-dh}

# The shards K in 1..$1 of directory $2 without a finished sweep.json, as an array
# specification ("1-3,5"); empty if every shard is finished.
unfinished() {
    local shards=$1 out=$2 k spec="" first=0 last=0
    for k in $(seq 1 "$shards"); do
        [ -f "$out/shard-$k/sweep.json" ] && continue
        if [ "$first" -gt 0 ] && [ "$k" -eq $((last + 1)) ]; then
            last=$k
            continue
        fi
        [ "$first" -gt 0 ] && spec="$spec,$(range "$first" "$last")"
        first=$k last=$k
    done
    [ "$first" -gt 0 ] && spec="$spec,$(range "$first" "$last")"
    echo "${spec#,}"
}

range() { if [ "$1" -eq "$2" ]; then echo "$1"; else echo "$1-$2"; fi; }

# "shard 2 (of 8)" or "shards 2,5-6 (of 8)" for the array specification $1 (SHARDS is $shards).
shards_phrase() {
    case "$1" in
    *[,-]*) echo "shards $1 (of $shards)" ;;
    *) echo "shard $1 (of $shards)" ;;
    esac
}

# The jobs of the submission in $1 (OUTDIR/logs/jobs) that Slurm still holds as pending,
# running or about to end, one "ID STATE" a line. When squeue fails (no controller, no
# squeue), prints its message on one line instead and returns 1: an unread queue is not an
# empty one.
active_jobs() {
    local ids listed
    [ -f "$1/logs/jobs" ] || return 0
    ids=$(tr -s ' \n' ',,' <"$1/logs/jobs" | sed 's/^,//; s/,$//')
    [ -n "$ids" ] || return 0
    if ! listed=$(squeue -h -t all -j "$ids" -o '%i %T' 2>&1); then
        # Given a single id that Slurm no longer holds (purged after MinJobAge), squeue
        # fails with this message: that job has ended.
        case "$listed" in *"Invalid job id specified"*) return 0 ;; esac
        listed=$(echo "$listed" | sed '/^$/d' | tr '\n' ' ')
        listed=${listed% }
        echo "${listed:-squeue failed and said nothing}"
        return 1
    fi
    echo "$listed" |
        awk '$2 ~ /^(PENDING|RUNNING|CONFIGURING|COMPLETING|SUSPENDED|REQUEUED|REQUEUE_FED|REQUEUE_HOLD|RESIZING|SIGNALING|STAGE_OUT|STOPPED)$/'
}

# Checks the sweep arguments "$@" here, before anything is submitted, as every shard checks
# them before it runs (the same scenario, keys, values and limits; exit 2 on bad input). dh
# has no validate-only mode of `sweep`; it runs the last shard a sweep may have,
# 100000/100000 (100,000 runs is the most a sweep may have), into a temporary directory. That
# shard holds no run unless the sweep has exactly 100,000, and then one, so the cost is the
# sweep's validation (every run built; it grows with the number of runs) plus at most one run.
check_tmp=""
trap '[ -z "$check_tmp" ] || rm -rf "$check_tmp"' EXIT
check_arguments() {
    local rc=0
    check_tmp=$(mktemp -d "${TMPDIR:-/tmp}/dh-sweep-check.XXXXXX")
    "$dh" -q --no-progress -j 1 sweep "$@" --shard 100000/100000 --out "$check_tmp/check" || rc=$?
    # 1 with the files written: the one run failed, which is a row of the sweep, not bad input.
    if [ "$rc" -eq 1 ] && [ -f "$check_tmp/check/sweep.json" ]; then rc=0; fi
    rm -rf "$check_tmp"
    check_tmp=""
    case $rc in
    0) ;;
    2)
        echo "error: dh refused the sweep arguments (its message is above); nothing submitted" >&2
        exit 2
        ;;
    *)
        echo "error: could not check the sweep arguments: \`$dh -q sweep ... --shard 100000/100000\` exited with $rc (its message, if any, is above); nothing submitted (DH must name a dh binary that runs on this host, too)" >&2
        exit 1
        ;;
    esac
}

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
    rc=0
    "$dh" -q merge "${dirs[@]}" --out "$out/sweep" || rc=$?
    if [ "$rc" -eq 0 ]; then
        echo "merged into $out/sweep" >&2
    elif [ "$rc" -eq 1 ] && [ -f "$out/sweep/sweep.json" ]; then
        echo "merged into $out/sweep; some runs failed, see the error column of $out/sweep/sweep.csv" >&2
    fi
    exit "$rc"
    ;;
--status)
    if [ $# -ne 2 ] || [ -z "$2" ]; then
        echo "usage: $0 --status OUTDIR" >&2
        exit 2
    fi
    out=$2
    if [ ! -f "$out/submission" ]; then
        echo "error: \`$out\` holds no submission of this script (no $out/submission)" >&2
        exit 2
    fi
    read -r shards _ <"$out/submission"
    todo=$(unfinished "$shards" "$out")
    echo "submission: $(cat "$out/submission")"
    finished=0
    for k in $(seq 1 "$shards"); do [ -f "$out/shard-$k/sweep.json" ] && finished=$((finished + 1)); done
    echo "shards finished: $finished of $shards${todo:+ (unfinished: $todo)}"
    if [ -f "$out/sweep/sweep.json" ]; then echo "merged: $out/sweep"; else echo "merged: no"; fi
    if jobs=$(active_jobs "$out"); then
        echo "jobs in the queue: ${jobs:-none}" | sed '2,$s/^/  /'
        exit 0
    fi
    echo "jobs in the queue: unknown, the queue could not be read (squeue: $jobs)"
    exit 1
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
if [ -z "$out" ]; then
    # An empty OUTDIR would put logs/ and the shards at the file system's root.
    echo "error: OUTDIR must not be empty" >&2
    exit 2
fi
# Each task's --out (OUTDIR/shard-K) and --shard (K/SHARDS) are this script's; given again
# they made dh's check fail with "cannot be used multiple times". Every spelling dh's parser
# (clap) takes: --out DIR, --out=DIR, -o DIR, -oDIR, -o=DIR, --shard K/N, --shard=K/N, and
# -o at the end of a word of short flags that take no value (-q, -h, -V): -qo DIR, -qoDIR.
# A short flag that takes a value (-s, -j) takes the rest of its word (-jo is -j o).
sets_out_or_shard() {
    local rest
    case "$1" in
    --out | --out=* | --shard | --shard=*) return 0 ;;
    --*) return 1 ;;
    -?*) rest=${1#-} ;;
    *) return 1 ;;
    esac
    while [ -n "$rest" ]; do
        case "$rest" in
        o*) return 0 ;;
        [qhV]*) rest=${rest#?} ;;
        *) return 1 ;;
        esac
    done
    return 1
}
for arg in "$@"; do
    if sets_out_or_shard "$arg"; then
        echo "error: \`$arg\` among the sweep arguments: this script sets --out (OUTDIR/shard-K) and --shard (K/SHARDS) of every shard itself; remove it and give OUTDIR and SHARDS instead; nothing submitted" >&2
        exit 2
    fi
done
record=$(printf '%q ' "$shards" "$@")
record=${record% }
todo=1-$shards
if [ -e "$out" ] && [ -n "$(ls -A "$out" 2>/dev/null)" ]; then
    if [ ! -f "$out/submission" ]; then
        echo "error: OUTDIR \`$out\` is not empty and holds no submission of this script (no \`submission\` file): give each sweep its own directory" >&2
        exit 2
    fi
    if [ "$(cat "$out/submission")" != "$record" ]; then
        echo "error: OUTDIR \`$out\` holds another sweep: \`$(cat "$out/submission")\`, not \`$record\`; give each sweep its own directory (the same SHARDS and arguments resume the one there)" >&2
        exit 2
    fi
    if ! jobs=$(active_jobs "$out"); then
        echo "error: the queue could not be read (squeue: $jobs), so jobs of the submission into \`$out\` may still be pending or running; nothing submitted: try again when squeue answers (the job ids are in $out/logs/jobs)" >&2
        exit 1
    fi
    if [ -n "$jobs" ]; then
        echo "error: jobs of the submission into \`$out\` are still in the queue ($(echo "$jobs" | tr '\n' ',' | sed 's/,$//; s/,/, /g')): wait for them to end, or scancel them, before resuming" >&2
        exit 2
    fi
    if [ -f "$out/sweep/sweep.json" ]; then
        echo "nothing to do: $out/sweep is already merged"
        exit 0
    fi
    resuming=1
    todo=$(unfinished "$shards" "$out")
fi
check_arguments "$@"
if [ -n "${resuming:-}" ]; then
    if [ -n "$todo" ]; then
        echo "resuming $out: $(shards_phrase "$todo") to run, then the merge"
    else
        echo "resuming $out: every shard is finished, the merge to run"
    fi
fi
# What this call creates, so that a submission sbatch rejects leaves OUTDIR as it was.
new_out="" new_logs=""
[ -d "$out" ] || new_out=1
[ -d "$out/logs" ] || new_logs=1
mkdir -p "$out/logs"
out=$(cd "$out" && pwd)
case "$dh" in */*) dh=$(cd "$(dirname "$dh")" && pwd)/$(basename "$dh") ;; esac
export DH=$dh
cpus=${CPUS:-1}
script=$(cd "$(dirname "$0")" && pwd)/$(basename "$0")
read -r -a extra <<<"${SBATCH_ARGS:-}"

# A job sbatch accepted: OUTDIR now belongs to this submission.
accepted() {
    echo "$record" >"$out/submission"
    echo "$1" >>"$out/logs/jobs"
}

dependency=()
sweep_job=""
if [ -n "$todo" ]; then
    if ! sweep_job=$(sbatch --parsable "${extra[@]}" --job-name=dh-sweep \
        --array="$todo${MAX_PARALLEL:+%$MAX_PARALLEL}" --cpus-per-task="$cpus" \
        --open-mode=append --output="$out/logs/shard-%a.log" \
        "$script" --task "$shards" "$out" "$@"); then
        [ -z "$new_logs" ] || rmdir "$out/logs" 2>/dev/null || true
        [ -z "$new_out" ] || rmdir "$out" 2>/dev/null || true
        echo "error: sbatch rejected the array job of the shards (its message is above); nothing submitted" >&2
        exit 1
    fi
    sweep_job=${sweep_job%%;*}
    accepted "$sweep_job"
    dependency=(--dependency="afterok:$sweep_job" --kill-on-invalid-dep=yes)
fi
if ! merge_job=$(sbatch --parsable "${extra[@]}" --job-name=dh-merge "${dependency[@]}" \
    --open-mode=append --output="$out/logs/merge.log" \
    "$script" --merge "$shards" "$out"); then
    if [ -n "$sweep_job" ]; then
        echo "error: sbatch rejected the merge job (its message is above), but the array $sweep_job of $(shards_phrase "$todo") is submitted: when its tasks have ended, run the same command again to submit the merge (and any shard that did not finish), or \`scancel $sweep_job\`" >&2
    else
        echo "error: sbatch rejected the merge job (its message is above); nothing submitted" >&2
    fi
    exit 1
fi
merge_job=${merge_job%%;*}
accepted "$merge_job"
if [ -n "$sweep_job" ]; then
    echo "submitted: sweep array $sweep_job, $(shards_phrase "$todo"); merge $merge_job -> $out/sweep"
else
    echo "submitted: merge $merge_job (every shard is finished) -> $out/sweep"
fi
