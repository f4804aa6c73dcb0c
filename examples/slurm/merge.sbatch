#!/bin/bash
# Merges the shard files of examples/slurm/search.sbatch into one file, equal line for line to
# the unsharded `cck search`. Submit it after the array, as a dependent job:
#
#   array=$(sbatch --parsable --array=0-15 examples/slurm/search.sbatch ...)
#   sbatch --dependency=afterok:${array%%;*} examples/slurm/merge.sbatch walls.jsonl
#
# Argument: the merged file (default: $CCK_MERGED, else merged.jsonl). Environment: CCK_SHARDS,
# CCK_DIR and CCK as for search.sbatch. A shard file that is missing, cut short or incomplete is
# named and the job fails; rerun that shard (resubmit the array) and submit the merge again.
#SBATCH --job-name=cck-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=cck-merge-%j.log
set -euo pipefail

n=${CCK_SHARDS:?set CCK_SHARDS to the number of shards, as for search.sbatch}
dir=${CCK_DIR:-shards}
cck=${CCK:-cck}
out=${1:-${CCK_MERGED:-merged.jsonl}}
files=()
for ((i = 0; i < n; i++)); do
    files+=("$dir/shard-$i-of-$n.jsonl")
done
exec "$cck" search merge "${files[@]}" --out "$out"
