#!/usr/bin/env bash
# Regenerates docs/lowrank-sweep.md: windows 20, 60, 240 x Hankel off/on x truncated SVD, SVT, SoftImpute,
# robust PCA x the survey's four noise types, mean MPJPE over the clean recordings in $SKELFILT_DATA/clean
# (crates/skelfilt/examples/lowrank_sweep.rs). Each recording is cut to 240 + SCORED + 120 frames and SCORED
# frames after the first 240 are scored. The 20- and 60-frame windows take about 12 minutes on 2 cores with
# SCORED = 20; each 240-frame cell about 8 minutes more, so the whole table wants a many-core machine.
# The report is rewritten after every cell, so a stopped run leaves the cells it finished.
# Usage: scripts/lowrank_sweep.sh [SCORED_FRAMES (20)] [THREADS (2)]
set -euo pipefail
cd "$(dirname "$0")/.."
export SKELFILT_DATA="${SKELFILT_DATA:-$(cd .. && pwd)/shared/data}"
cargo build --release -p skelfilt --example lowrank_sweep
./target/release/examples/lowrank_sweep docs/lowrank-sweep.md "${1:-20}" "${2:-2}"
