#!/usr/bin/env bash
# Bounded soak of `skelfilt serve`: 16 streams at 500 Hz for 20 s by default; fails on any lost, rejected or
# reordered frame or on daemon memory growth; reports (without failing) refined frames the soak client itself lost
# from its subscriber buffer while it stalled. Usage: scripts/soak.sh [STREAMS HZ SECONDS]
# SOAK_PROFILE=dev reuses the test build (what scripts/test-all.sh does); the default is a release build.
# SOAK_PRESET=kalman picks the daemon's preset; SOAK_DAEMON_CPU=0 pins the daemon with `taskset -c 0`. The scale
# check of docs/daemon-latency.md (after one run of this script has built it; not the build under chrt):
#   SOAK_PRESET=kalman SOAK_DAEMON_CPU=0 chrt -f 10 taskset -c 1 target/release/examples/soak 64 1000 20
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${SOAK_PROFILE:-release}" = dev ]; then
    cargo build -p skelfilt-daemon --bins --example soak
    dir=target/debug
else
    cargo build --release -p skelfilt-daemon --bins --example soak
    dir=target/release
fi
exec "$dir/examples/soak" "${1:-16}" "${2:-500}" "${3:-20}"
