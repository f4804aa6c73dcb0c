#!/bin/bash
# One shard of a `cck search` grid per job-array task; the shard files go to $CCK_DIR.
#
#   export CCK=$PWD/target/release/cck CCK_SHARDS=16 CCK_DIR=$PWD/shards
#   sbatch --array=0-15 --cpus-per-task=8 examples/slurm/search.sbatch \
#       --scenario walls --tau 2 --observables 5,9 --dilation 1.1,1.5 --seed 1,2,3 --trials 1000
#
# Arguments: the grid flags of `cck search` (everything but --shard and --out, which this script
# sets). Environment (sbatch passes the submitting shell's on to the tasks):
#   CCK_SHARDS  the number of shards n (required); task i of the array runs shard i/n
#   CCK_DIR     the folder of the shard files shard-<i>-of-<n>.jsonl (default: shards)
#   CCK         the cck binary (default: cck on PATH)
# The search runs on --cpus-per-task threads. Resumable: a task whose shard file already holds
# every row of its shard skips it, so resubmitting the whole array reruns only the shards that
# did not finish. Shards of the same n run in any order and on any nodes.
#SBATCH --job-name=cck-search
#SBATCH --cpus-per-task=1
#SBATCH --output=cck-search-%A_%a.log
set -euo pipefail

i=${SLURM_ARRAY_TASK_ID:?submit this script as a job array, e.g. sbatch --array=0-15}
n=${CCK_SHARDS:?set CCK_SHARDS to the number of shards (the array is 0..CCK_SHARDS-1)}
dir=${CCK_DIR:-shards}
cck=${CCK:-cck}
if (( i < 0 || i >= n )); then
    echo "array task $i is outside the shards 0..$((n - 1)) of CCK_SHARDS=$n" >&2
    exit 2
fi
[[ $# -gt 0 ]] || { echo "give the grid flags of cck search (--scenario, --tau, --observables, --dilation, ...)" >&2; exit 2; }
threads=${SLURM_CPUS_PER_TASK:-1}
mkdir -p "$dir"
out=$dir/shard-$i-of-$n.jsonl
echo "shard $i/$n on $threads thread(s) of $(hostname -s) → $out"
# cck's thread pool takes its size from RAYON_NUM_THREADS.
RAYON_NUM_THREADS=$threads exec "$cck" search "$@" --shard "$i/$n" --skip-complete --out "$out"
