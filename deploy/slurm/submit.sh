#!/usr/bin/env bash
# Submit a kneerig sweep to Slurm: an array of TASKS shard jobs, then the
# merge job depending on all of them (afterok). Extra arguments go to both
# sbatch calls (e.g. --partition=…); with --wait the script returns when the
# merge has run, with its exit status.
#
#   deploy/slurm/submit.sh PROBLEM OUTDIR TASKS [sbatch options…]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
problem=$(realpath "${1:?usage: submit.sh PROBLEM OUTDIR TASKS [sbatch options]}")
mkdir -p "${2:?}"
out=$(realpath "$2")
tasks=${3:?}
shift 3
array_opts=()
for a in "$@"; do [[ $a == --wait ]] || array_opts+=("$a"); done
jid=$(sbatch --parsable --array="1-$tasks" --chdir="$out" "${array_opts[@]}" "$here/sweep.sbatch" "$problem" "$out")
jid=${jid%%;*}
echo "array job $jid: $tasks shard(s)" >&2
sbatch --dependency="afterok:$jid" --kill-on-invalid-dep=yes --chdir="$out" "$@" \
    --job-name=kneerig-sweep-merge --output=kneerig-sweep-merge-%j.out "$here/sweep.sbatch" "$problem" "$out"
