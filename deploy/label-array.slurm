#!/usr/bin/env bash
# Labels a folder of drives on a Slurm array of 8 tasks, shard SLURM_ARRAY_TASK_ID + 1 of 8
# (the array starts at 0), then merges once every task is done:
#   jobid=$(sbatch --parsable deploy/label-array.slurm /scratch/boreas /scratch/labelled)
#   sbatch --dependency=afterok:$jobid --wrap "radar-ism merge /scratch/labelled"
# Install once on the cluster (a Rust toolchain from rustup, no GPU needed):
#   cargo install --locked --path cli --bin radar-ism
# or run the container of deploy/Containerfile through Apptainer:
#   apptainer exec docker-archive://radar-ism.tar radar-ism ...
#SBATCH --job-name=radar-ism-label
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=24:00:00
#SBATCH --requeue
set -euo pipefail
src=${1:?usage: sbatch label-array.slurm SRC OUT}
out=${2:?usage: sbatch label-array.slurm SRC OUT}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-2}
radar-ism label --dataset "${DATASET:-boreas}" "$src" --out "$out" --shard env --shards 8
