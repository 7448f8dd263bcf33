#!/usr/bin/env bash
# Decoder architecture study, supporting decision 018 (docs/decisions/018-decoder-size.md): the
# same reduced training budget for every architecture (30 procedural sweet peppers, seeds 0..29,
# 200 epochs of 4 shapes x 2048 samples), then a known-pose latent fit to 10 held-out shapes
# each, then `fruitmap bench decoder` for the cost. Two trainings run at a time, one torch
# thread each. Usage: studies/decoder_study.sh [OUT]
set -euo pipefail
out=${1:-study_out/decoder}
mkdir -p "$out"
fm=".venv/bin/fruitmap"
train() {  # name layers width [skip]
  local skip=()
  [[ $# -ge 4 ]] && skip=(--skip "$4")
  nice "$fm" prior train --species sweet_pepper --procedural sweet_pepper --count 30 \
    --epochs 200 --shapes-per-batch 4 --points-per-shape 2048 --layers "$2" --width "$3" \
    "${skip[@]}" --threads 1 --no-progress --out "$out/$1.pt" > "$out/$1.train.log" 2>&1
  nice "$fm" prior eval "$out/$1.pt" --count 10 --threads 1 --json "$out/$1.eval.json" \
    --markdown "$out/$1.eval.md" > "$out/$1.eval.log" 2>&1
}
train 4x64 4 64 & train 4x96 4 96 & wait
train 4x128 4 128 & train 4x128s2 4 128 2 & wait
priors=()
for name in 4x64 4x96 4x128 4x128s2; do priors+=(--prior "$out/$name.pt"); done
"$fm" bench decoder --arch 3x128 --arch 5x128 --arch 3x256 --arch 8x512s4 "${priors[@]}" \
  --out "$out/bench"
