#!/usr/bin/env bash
# Issue 14 (part 6): the GPU proof in one command, sized for <= 9 minutes on one H100 including
# start-up. Trains the `small` preset (bf16, channels-last, the loader fed from pre-rendered
# shards carried with the tree) for PROOF_TRAIN_SECONDS on generated HISS-style data, evaluates
# on the held-out test scenes (per-class table with the raw SGBM row, without and with stereo
# guidance) and times inference at 640x360, 10 DDPM steps, without and with guidance.
#
#   bash bench/proof_gpu.sh prerender      # beforehand, on any machine (CPU): render + slim the
#                                          # shards into $PROOF_SHARDS (not on the GPU's clock)
#   bash bench/proof_gpu.sh [OUT]          # on the GPU machine (carry bench/data/proof_gpu)
#   PROOF_DRY=1 bash bench/proof_gpu.sh [OUT]   # CPU dry run: tiny synthetic shards, 2 steps,
#                                          # small sizes; the same commands end to end
#
# Environment: PYTHON (default python), PROOF_SHARDS (default bench/data/proof_gpu/shards),
# PROOF_HELDOUT (default bench/data/proof_gpu/heldout: 15 scenes x 2 views of other scene seeds,
# all evaluated: 30 held-out frames),
# PROOF_TRAIN_SECONDS (default 300), PROOF_DEVICE (default cuda; cpu when PROOF_DRY=1).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python}
SHARDS=${PROOF_SHARDS:-bench/data/proof_gpu/shards}
HELDOUT=${PROOF_HELDOUT:-bench/data/proof_gpu/heldout}

if [[ "${1:-}" == "prerender" ]]; then
  # 40 scenes x 2 views at 320x180 (scenes split train / val / test by scene), then only the
  # members training and evaluation read, and 15 held-out scenes x 2 views. On the 2-core CPU:
  # 686 s and 136 s, 23.3 + 8.6 MiB of slim shards (bench/RESULTS.md has the digests), inside
  # the 64 MiB a run can carry.
  TMP=${PROOF_RENDER_TMP:-$(mktemp -d)}
  TMP_HELDOUT=$(mktemp -d)
  trap 'rm -rf "$TMP_HELDOUT"; [[ -n "${PROOF_RENDER_TMP:-}" ]] || rm -rf "$TMP"' EXIT
  rm -rf "$SHARDS" "$HELDOUT"  # replaced: no stale shard of an earlier prerender in the digests
  $PY -m hiss_gen.cli.main render --scenes "${PROOF_SCENES:-40}" --views-per-scene 2 \
    --resolution 320x180 --seed 140 --layout shards --workers "${PROOF_WORKERS:-2}" --out "$TMP" \
    || [[ $? == 1 ]]  # exit 1: some scene failed (listed); go on with the others
  $PY bench/proof_gpu.py slim "$TMP/shards" "$SHARDS"
  # the held-out scenes: seed 612, every split of it evaluated (no scene of it is trained on)
  $PY -m hiss_gen.cli.main render --scenes "${PROOF_HELDOUT_SCENES:-15}" --views-per-scene 2 \
    --resolution 320x180 --seed 612 --layout shards --workers "${PROOF_WORKERS:-2}" --out "$TMP_HELDOUT" \
    || [[ $? == 1 ]]
  $PY bench/proof_gpu.py slim "$TMP_HELDOUT/shards" "$HELDOUT"
  # the shards' digests (paths from the repo root; `sha256sum -c` there checks a carried copy):
  # same seeds, same bytes, so a rerun anywhere must print the same
  sha256sum "$SHARDS"/*.tar "$HELDOUT"/*.tar | tee "$(dirname "$SHARDS")/SHA256SUMS"
  du -sh "$SHARDS" "$HELDOUT"
  exit 0
fi

OUT=${1:-bench/data/proof_gpu_run}  # git-ignored, beside the pre-rendered shards
mkdir -p "$OUT"
t_start=$(date +%s)
if [[ "${PROOF_DRY:-0}" == "1" ]]; then
  DEV=${PROOF_DEVICE:-cpu}
  SHARDS="$OUT/shards"
  rm -rf "$SHARDS" "$OUT/run"
  $PY bench/proof_gpu.py synthetic "$SHARDS" --size 64x48
  TRAIN=(--preset tiny --crop 32x24 --batch-size 2 --num-workers 0 --max-steps 2
         --max-disp 16 --val-every 2 --val-steps 2 --val-max-frames 2 --save-every 2)
  EVAL=(--steps 2)
  LAT=(--size 64x36 --steps 2 --repeats 1)
else
  DEV=${PROOF_DEVICE:-cuda}
  if ! ls "$SHARDS"/test-*.tar >/dev/null 2>&1; then
    echo "proof_gpu.sh: no pre-rendered shards in $SHARDS (train/val/test-*.tar); run" \
         "'bash bench/proof_gpu.sh prerender' first and carry bench/data/proof_gpu" >&2
    exit 2
  fi
  # small preset (8.7 M params), the paper's x0 / cosine / 128 steps / pyramid-noise defaults;
  # max-disp 80: tabletop views at 320x180 reach about 62 px of GT disparity;
  # the time budget, not the step count, bounds the run (validation + export at the stop)
  TRAIN=(--preset small --crop 320x176 --batch-size 24 --num-workers 6 --max-steps 100000
         --time-budget "${PROOF_TRAIN_SECONDS:-300}" --lr 3e-4 --max-disp 80
         --val-every 1000 --val-steps 10 --val-max-frames 8 --save-every 100000)
  EVAL=(--steps 10)
  LAT=(--size 640x360 --steps 10 --repeats 5)
fi

echo "== train ($DEV)"
if [[ "$DEV" == cpu* ]]; then export ACCELERATE_USE_CPU=true; fi
$PY -m d3roma.train --data "$SHARDS" --split train --val-data "$SHARDS" --val-split val \
  --out "$OUT/run" --mixed-precision bf16 --channels-last --no-progress "${TRAIN[@]}"

echo "== evaluate held-out scenes"
if [[ "${PROOF_DRY:-0}" != "1" ]] && ls "$HELDOUT"/*.tar >/dev/null 2>&1; then
  EVAL_DATA=(--data "$HELDOUT" --split train,val,test)   # 30 frames of other scene seeds
else
  EVAL_DATA=(--data "$SHARDS" --split test)
  [[ "${PROOF_DRY:-0}" == "1" ]] || echo "proof_gpu.sh: no $HELDOUT; evaluating the test split only" >&2
fi
$PY -m d3roma.evaluate --ckpt "$OUT/run" "${EVAL_DATA[@]}" --guidance none,stereo \
  --device "$DEV" --out "$OUT/eval_test" --quiet "${EVAL[@]}"

echo "== inference latency"
$PY bench/proof_gpu.py latency --ckpt "$OUT/run" --data "$SHARDS" --device "$DEV" \
  --out "$OUT/latency.json" "${LAT[@]}"

echo "== proof_gpu.sh: done in $(( $(date +%s) - t_start )) s; results in $OUT"
