#!/usr/bin/env bash
# Issue 6 proof on a CPU machine: render held-out-split HISS-style data, train the `cpu` preset,
# evaluate against the raw SGBM sensor with and without stereo guidance.
# Exactly the commands behind the "proof" table in bench/RESULTS.md. Usage: bash bench/proof_bench.sh [OUT]
set -euo pipefail
OUT=${1:-bench/data/proof}  # git-ignored
STEPS=${STEPS:-1200}
hiss-gen render --scenes 30 --views-per-scene 3 --resolution 320x180 --seed 100 --out "$OUT/data"
d3roma-train --data "$OUT/data" --split train --val-data "$OUT/data" --val-split val \
  --out "$OUT/run" --preset cpu --crop 160x112 --batch-size 4 --max-steps "$STEPS" --max-disp 64 \
  --lr 5e-4 --val-every 400 --save-every 400 --val-max-frames 6 --num-workers 1 --no-progress
CKPT=$(ls -d "$OUT"/run/checkpoints/step-* | tail -n 1)
for split in val test; do
  d3roma-eval --ckpt "$CKPT" --data "$OUT/data" --split "$split" --guidance none,stereo \
    --out "$OUT/eval_$split" --quiet
done
mkdir -p bench/results
cp "$OUT/eval_val/metrics.json" bench/results/proof_eval_val.json
cp "$OUT/eval_test/metrics.json" bench/results/proof_eval_test.json
