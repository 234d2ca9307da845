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
# Environment: PYTHON (default python), TRAIN_SCENES (default 24), TEST_SCENES (default 10: 30 held-out frames), BUDGET (seconds of training per run,
# default 2100), TARGETS (default "direct residual"; each run trains in its own process with one
# thread, niced, so that a shared machine stays usable), STEPS (sampling steps, default 10),
# SCALES / ALPHAS (stereo / raw guidance strengths of the ablation, default 1,10 / 1),
# MAX_FRAMES (frames per split of the ablation, at most; default 30: the verdicts come from
# intervals over frames), TAG (prefix of the ablation's JSON
# names, bench/results/guidance_${TAG}<target>.json, default none).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python}
OUT=${1:-data/proof}
BUDGET=${BUDGET:-2100}
TARGETS=${TARGETS:-direct residual}
mkdir -p "$OUT"

# Training data: seed 100, scenes 0-23 (0, 3, 14, 18 are val by hiss_gen.run.seeds.assign_split,
# the rest train; 22 fails: no room for a cabinet). Held-out scenes: seed 612 (other scene
# seeds than any training scene), rendered beside the training once every run has listed its
# frames; every split of it is held out, so the ablation reports on train,val,test of it (30
# frames at the default 10 scenes). Reruns resume.
render() {  # OUT SEED SCENES WORKERS NICENESS
  nice -n "$5" $PY -m hiss_gen.cli.main render --scenes "$3" --views-per-scene 3 \
    --resolution 320x180 --seed "$2" --spp-rgb 4 --denoise none --workers "$4" --out "$1"
}
# exit status 1 = some scene failed (scene 22, listed in the output): go on with the others
render "$OUT/data" 100 "${TRAIN_SCENES:-24}" 2 10 || [[ $? == 1 ]]

pids=()
for t in $TARGETS; do
  OMP_NUM_THREADS=1 nice -n 10 $PY -m d3roma.train --data "$OUT/data" --split train \
    --val-data "$OUT/data" --val-split val --out "$OUT/run_$t" --preset cpu --target "$t" \
    --crop 160x112 --batch-size 4 --max-disp 64 --lr 5e-4 --max-steps 100000 \
    --time-budget "$BUDGET" --val-every 500 --save-every 100000 --val-max-frames 6 \
    --num-workers 0 --no-progress > "$OUT/train_$t.log" 2>&1 &
  pids+=($!)
done
for t in $TARGETS; do
  until grep -q "start step" "$OUT/train_$t.log" 2>/dev/null; do sleep 5; done
done
render "$OUT/heldout" 612 "${TEST_SCENES:-10}" 2 10 > "$OUT/render_heldout.log" 2>&1 &
render_pid=$!
for p in "${pids[@]}"; do wait "$p"; done
wait "$render_pid"

# the guidance ablation: settings chosen on val (training scenes' seed, held out by split),
# reported on the held-out test scenes; one process per checkpoint
for t in $TARGETS; do
  OMP_NUM_THREADS=1 nice -n 10 $PY bench/guidance_bench.py --ckpt "$t=$OUT/run_$t" \
    --data "$OUT/heldout" --split train,val,test --select-data "$OUT/data" --select-split val \
    --max-frames "${MAX_FRAMES:-30}" --scales "${SCALES:-1,10}" --alphas "${ALPHAS:-1}" \
    --steps "${STEPS:-10}" --out "bench/results/guidance_${TAG:-}$t.json" > "$OUT/guidance_$t.log" 2>&1 &
  pids+=($!)
done
wait
cat "$OUT"/guidance_*.log
