#!/usr/bin/env bash
# The CPU proof (issues 6 and 14): render HISS-style data at 320x180, train the `cpu` preset at
# the paper's defaults (x0 prediction, cosine schedule, T = 128, pyramid noise, 10 DDPM steps)
# once per diffusion target, concurrently and for the same wall-clock budget, then the guidance
# ablation (bench/guidance_bench.py: none / stereo at several strengths / raw, per class, with
# the raw SGBM row) on the held-out scenes: chosen on val, reported on val and test.
# Exactly the commands behind the proof sections of bench/RESULTS.md.
#
#   bash bench/proof_bench.sh [OUT]          # OUT default data/proof (git-ignored)
#
# Environment: PYTHON (default python), SCENES (default 30), BUDGET (seconds of training per run,
# default 2100), TARGETS (default "direct residual"; each run trains in its own process with one
# thread, niced, so that a shared machine stays usable), STEPS (sampling steps, default 10).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python}
OUT=${1:-data/proof}
SCENES=${SCENES:-30}
BUDGET=${BUDGET:-2100}
TARGETS=${TARGETS:-direct residual}
mkdir -p "$OUT"

# seed 100: scenes 0, 3, 14, 18 are val and 29 is test (hiss_gen.run.seeds.assign_split), the
# rest train; a rerun resumes and skips finished scenes
nice -n 10 $PY -m hiss_gen.cli.main render --scenes "$SCENES" --views-per-scene 3 \
  --resolution 320x180 --seed 100 --spp-rgb 4 --denoise none --workers 2 --out "$OUT/data"

pids=()
for t in $TARGETS; do
  OMP_NUM_THREADS=1 nice -n 10 $PY -m d3roma.train --data "$OUT/data" --split train \
    --val-data "$OUT/data" --val-split val --out "$OUT/run_$t" --preset cpu --target "$t" \
    --crop 160x112 --batch-size 4 --max-disp 64 --lr 5e-4 --max-steps 100000 \
    --time-budget "$BUDGET" --val-every 500 --save-every 100000 --val-max-frames 6 \
    --num-workers 0 --no-progress > "$OUT/train_$t.log" 2>&1 &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done

ckpts=()
for t in $TARGETS; do ckpts+=(--ckpt "$t=$OUT/run_$t"); done
OMP_NUM_THREADS=2 nice -n 10 $PY bench/guidance_bench.py "${ckpts[@]}" --data "$OUT/data" \
  --split test --select-split val --steps "${STEPS:-10}" --out bench/results/guidance.json
