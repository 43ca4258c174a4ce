#!/usr/bin/env bash
# Fuzzes the file readers (cargo-fuzz targets in fuzz/: trc, c3d, csv; mcap on request) for a bounded time each.
#
#   scripts/fuzz.sh            # 60 s per target: trc, c3d, csv
#   FUZZ_SECONDS=300 scripts/fuzz.sh c3d
#   scripts/fuzz.sh mcap       # the MCAP reader: not in the default list (see below)
#
# The mcap target finds an out-of-memory input within minutes, inside the mcap crate (0.26): a string in a record
# (the Header's profile, for one) declares up to 4 GiB and binrw reserves that much before reading it. Without an
# address-space limit the reservation is never touched and `read` returns an error (6 MB RSS on the input that
# fuzzing found); under `ulimit -v` the process aborts. It stays out of CI's list until the crate bounds string
# lengths by the record's. Its seeds are the TRC seeds converted to MCAP by a built `skelfilt` binary, if any.
#
# Works on the stable toolchain: cargo-fuzz needs nightly-only rustc flags (-Zsanitizer=address, sancov), which
# RUSTC_BOOTSTRAP=1 unlocks. Needs a C++ compiler (libFuzzer is built from source by libfuzzer-sys) and
# cargo-fuzz (installed here if missing). Seeds: the TRC and C3D files of the shared data folder
# (SKELFILT_DATA, default ../shared/data next to the repository), read from a temporary folder deleted on exit;
# new inputs libFuzzer finds go to the git-ignored fuzz/corpus/<target>/.
# A crash leaves its input in fuzz/artifacts/<target>/ and makes this script fail.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
secs="${FUZZ_SECONDS:-60}"
data="${SKELFILT_DATA:-$root/../shared/data}"
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(trc c3d csv)

command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
cd "$root/fuzz"
export RUSTC_BOOTSTRAP=1
seeds="$(mktemp -d)"
trap 'rm -rf "$seeds"' EXIT
for target in "${targets[@]}"; do
    mkdir -p "corpus/$target" "$seeds/$target"
    if [ "$target" = mcap ] && [ -d "$data" ]; then
        bin=""
        for b in "$root/target/release/skelfilt" "$root/target/debug/skelfilt"; do
            [ -x "$b" ] && bin="$b" && break
        done
        if [ -n "$bin" ]; then
            find "$data" -name "*.trc" -size -800k | while read -r trc; do
                "$bin" refine "$trc" -o "$seeds/mcap/$(basename "$trc" .trc).mcap" --filter one_euro >/dev/null 2>&1 || true
            done
        fi
    elif [ "$target" != csv ] && [ -d "$data" ]; then
        find "$data" -name "*.$target" -size -800k -exec cp {} "$seeds/$target/" \;
    fi
    echo "== fuzzing $target for ${secs}s"
    features=()
    [ "$target" = mcap ] && features=(--features mcap)
    cargo fuzz run ${features[@]+"${features[@]}"} "$target" "corpus/$target" "$seeds/$target" -- \
        -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048
done
