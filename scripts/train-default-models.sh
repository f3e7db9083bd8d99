#!/usr/bin/env bash
# Trains the shipped colour models config/models/{left,right}-{hand,objects}.rcm from
# frames of the synthetic world (two scenarios, so hands and objects are seen in many
# poses), one model per camera and class: the eyes have different tints (seed 5.1).
#
#   scripts/train-default-models.sh [RIPLEY_BIN] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release/ripley}
out=${2:-config/models}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
for scenario in demo pick-place; do
  "$bin" render --scenario "config/scenarios/$scenario.toml" --out "$work/$scenario" --frames 40 >/dev/null
done
for camera in left right; do
  for class in hand objects; do
    # Pool both scenarios' frames in one folder pair (stems made unique by scenario).
    pool="$work/pool-$camera-$class"
    mkdir -p "$pool/images" "$pool/masks"
    for scenario in demo pick-place; do
      for f in "$work/$scenario/$camera/images/"*.png; do
        stem=$(basename "$f" .png)
        cp "$f" "$pool/images/$scenario-$stem.png"
        cp "$work/$scenario/$camera/masks-$class/$stem.png" "$pool/masks/$scenario-$stem.png"
      done
    done
    "$bin" train --images "$pool/images" --masks "$pool/masks" --out "$out/$camera-$class.rcm" --fpr-max 0.001
  done
done
