#!/usr/bin/env bash
# Runs every check CI runs: format, lints, docs, Rust tests, the no_std build, and (when present) the Python
# package tests on a freshly built wheel in a venv. Usage: scripts/test-all.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export SKELFILT_DATA="${SKELFILT_DATA:-$(cd .. && pwd)/shared/data}"
export CARGO_TERM_COLOR=never

step() { printf '\n==> %s (%s)\n' "$*" "$(date -u +%H:%M:%S)"; df -h . | tail -n 1 | awk '{print "    disk: " $4 " free of " $2}'; }
# On CI (a clean clone, built once) incremental compilation only costs disk: several GB of target/debug/incremental.
if [ -n "${CI:-}" ]; then
    export CARGO_INCREMENTAL=0
fi

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo doc"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --exclude skelfilt-py

step "no_std build of skelfilt-filters"
cargo build -p skelfilt-filters --no-default-features

step "cargo test"
cargo test --workspace

step "bounded soak of skelfilt serve (16 streams x 500 Hz x 30 s)"
SOAK_PROFILE=dev scripts/soak.sh 16 500 30

step "fuzz the file readers (cargo-fuzz: trc, c3d, csv, 30 s each)"
FUZZ_SECONDS="${FUZZ_SECONDS:-30}" scripts/fuzz.sh

if [ -x scripts/test-python.sh ]; then
    step "python package"
    scripts/test-python.sh
fi
step "done"
