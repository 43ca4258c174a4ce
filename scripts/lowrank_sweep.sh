#!/usr/bin/env bash
# Regenerates docs/lowrank-sweep.md: windows 20, 60, 240 x Hankel off/on x truncated SVD, SVT, SoftImpute,
# robust PCA x the survey's four noise types, mean MPJPE over the clean recordings in $SKELFILT_DATA/clean
# (crates/skelfilt/examples/lowrank_sweep.rs). Each recording is cut to 240 + SCORED + 120 frames and SCORED
# frames after the first 240 are scored. With SCORED = 20 the 20- and 60-frame windows take about 25 minutes on
# one core; a 240-frame cell 20 s to 6 minutes without Hankel and up to half an hour with it (a 236 x 5P window
# per frame, iterated where the recording has gaps), so the whole table wants a many-core machine.
# The report is rewritten after every cell, so a stopped run leaves the cells it finished. SWEEP_WINDOWS=240 and
# SWEEP_DEPTHS=1 (comma lists) restrict the cells run; METHODS orders them.
# Usage: scripts/lowrank_sweep.sh [SCORED_FRAMES (20)] [THREADS (2)] [METHODS (tsvd,svt,soft_impute,rpca: which to run, in order)]
set -euo pipefail
cd "$(dirname "$0")/.."
export SKELFILT_DATA="${SKELFILT_DATA:-$(cd .. && pwd)/shared/data}"
cargo build --release -p skelfilt --example lowrank_sweep
./target/release/examples/lowrank_sweep docs/lowrank-sweep.md "${1:-20}" "${2:-2}" ${3:+"$3"}
