#!/usr/bin/env bash
# Regenerates docs/accuracy.md (and docs/accuracy.csv): `skelfilt eval` over every clean recording in
# $SKELFILT_DATA/clean, every catalogue method, the survey's four noise types, seed 2025; then the same with
# every recording resampled to the survey's 50 Hz first (`--rate 50`): docs/accuracy_50hz.md and .csv.
# Usage: scripts/accuracy.sh   (takes a few minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
export SKELFILT_DATA="${SKELFILT_DATA:-$(cd .. && pwd)/shared/data}"
cargo build --release -p skelfilt-daemon
./target/release/skelfilt eval "$SKELFILT_DATA/clean" --seed 2025 \
    --markdown docs/accuracy.md --csv docs/accuracy.csv
echo "wrote docs/accuracy.md and docs/accuracy.csv"
./target/release/skelfilt eval "$SKELFILT_DATA/clean" --seed 2025 --rate 50 \
    --markdown docs/accuracy_50hz.md --csv docs/accuracy_50hz.csv
echo "wrote docs/accuracy_50hz.md and docs/accuracy_50hz.csv"
