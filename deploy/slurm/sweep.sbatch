#!/usr/bin/env bash
# A kneerig sensitivity sweep as a Slurm job array, then a dependent merge.
#
# Submit with deploy/slurm/submit.sh (it does both steps), or by hand:
#
#   jid=$(sbatch --parsable --array=1-8 deploy/slurm/sweep.sbatch PROBLEM OUTDIR)
#   sbatch --dependency=afterok:$jid deploy/slurm/sweep.sbatch PROBLEM OUTDIR
#
# As an array task it runs shard K/N of the sweep into OUTDIR/shard-K-of-N
# (K from SLURM_ARRAY_TASK_ID counted from SLURM_ARRAY_TASK_MIN, N =
# SLURM_ARRAY_TASK_COUNT) on the task's CPUs; a task that is killed or
# requeued resumes its folder. Without an array it merges every shard
# folder of OUTDIR into OUTDIR/merged (checked complete and of one sweep).
# KNEERIG names the binary (default: kneerig on PATH); OUTDIR must be on a
# file system every node sees.
#SBATCH --job-name=kneerig-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=kneerig-sweep-%A_%a.out
set -euo pipefail
problem=${1:?usage: sweep.sbatch PROBLEM OUTDIR}
out=${2:?usage: sweep.sbatch PROBLEM OUTDIR}
kneerig=${KNEERIG:-kneerig}
if [[ -n "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    n=${SLURM_ARRAY_TASK_COUNT:?}
    k=$(( SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-1} + 1 ))
    exec "$kneerig" sweep --problem "$problem" --out "$out/shard-$k-of-$n" \
        --shard "$k/$n" --jobs "${SLURM_CPUS_PER_TASK:-1}"
else
    shopt -s nullglob
    shards=("$out"/shard-*-of-*)
    (( ${#shards[@]} > 0 )) || { echo "no shard folders in $out" >&2; exit 1; }
    exec "$kneerig" sweep merge "${shards[@]}" --out "$out/merged"
fi
