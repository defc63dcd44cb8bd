#!/usr/bin/env bash
# `just fuzz [SECONDS]`: every fuzz target (fuzz/fuzz_targets) for SECONDS each under
# libFuzzer (cargo fuzz, nightly toolchain, debug assertions and overflow checks on), from the
# seeds scripts/fuzz_seeds.py writes and the corpus earlier runs grew. A crash, a unit slower
# than 10 s or one over 2 GiB stops its target, leaves the input under
# ~/.cache/deixis/fuzz/artifacts/TARGET/ and fails the recipe. The runs, the corpus sizes and the
# failures go to bench/results/fuzz.json.
#
# `just fuzz-replay` (what CI runs): every target once over its seeds and the corpus earlier
# runs grew (libFuzzer's -runs=0), no mutation, so the same inputs give the same result on
# every run; a fault found by `just fuzz` and fixed stays fixed. Its figures are not written.
set -euo pipefail
mode="fuzz"
if [ "${1:-}" = "replay" ]; then
    mode="replay"
    shift
fi
seconds="${1:-60}"
root="$(cd "$(dirname "$0")/.." && pwd)"
state="${DEIXIS_FUZZ_DIR:-$HOME/.cache/deixis/fuzz}"
python="${DEIXIS_PYTHON:-$HOME/.cache/deixis/venv/bin/python}"
export CARGO_TARGET_DIR="${DEIXIS_FUZZ_TARGET:-$HOME/.cache/deixis/fuzz-target}"
cd "$root"

if ! rustup toolchain list | grep -q '^nightly'; then
    echo "fuzz: installing the nightly toolchain once (cargo fuzz needs it)"
    rustup toolchain install nightly --profile minimal
fi
if ! command -v cargo-fuzz >/dev/null; then
    echo "fuzz: installing cargo-fuzz once (cargo install cargo-fuzz --locked)"
    cargo install cargo-fuzz --locked
fi

rm -rf "$state/seeds"
"$python" scripts/fuzz_seeds.py "$state/seeds"
echo "fuzz: building the targets into $CARGO_TARGET_DIR (the first build takes about 15 minutes on 2 cores)"
cargo +nightly fuzz build

declare -A max_len=([agents]=65536 [mcap_file]=262144 [ros_import]=262144 [event]=65536 [config]=16384 [program]=16384)
results=()
failed=0
for target in $(cargo +nightly fuzz list); do
    corpus="$state/corpus/$target"
    artifacts="$state/artifacts/$target"
    mkdir -p "$corpus" "$artifacts" "$state/seeds/$target"
    log="$state/$target.log"
    status=0
    if [ "$mode" = "replay" ]; then
        echo "fuzz: $target, replaying $(find "$corpus" "$state/seeds/$target" -type f | wc -l) inputs"
        if ! cargo +nightly fuzz run "$target" "$corpus" "$state/seeds/$target" -- -runs=0 \
            -timeout=10 -rss_limit_mb=2048 -max_len="${max_len[$target]:-65536}" \
            -artifact_prefix="$artifacts/" > "$log" 2>&1; then
            failed=1
            echo "fuzz: $target FAILED on a kept input; the log is in $log:"
            grep -E "panicked at|ERROR: |SUMMARY" "$log" | head -5
        fi
        continue
    fi
    echo "fuzz: $target for ${seconds} s"
    cargo +nightly fuzz run "$target" "$corpus" "$state/seeds/$target" -- \
        -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
        -max_len="${max_len[$target]:-65536}" -artifact_prefix="$artifacts/" \
        -print_final_stats=1 > "$log" 2>&1 || status=$?
    runs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)"
    runs="${runs:-0}"
    found="$(grep -c -E '^(==[0-9]+== ERROR|SUMMARY): ' "$log" || true)"
    size="$(find "$corpus" -type f | wc -l)"
    if [ "$status" -ne 0 ]; then
        failed=1
        echo "fuzz: $target FAILED after $runs runs; the input is in $artifacts/ and the log in $log:"
        grep -E "panicked at|ERROR: libFuzzer|SUMMARY" "$log" | head -5
    else
        echo "fuzz: $target: $runs runs in ${seconds} s, corpus $size inputs, nothing found"
    fi
    results+=("{\"target\": \"$target\", \"seconds\": $seconds, \"runs\": $runs, \"corpus\": $size, \"failed\": $([ "$status" -ne 0 ] && echo true || echo false), \"reports\": $found}")
done

if [ "$mode" = "replay" ]; then
    exit "$failed"
fi
mkdir -p bench/results
{
    echo "{"
    echo "  \"command\": \"just fuzz $seconds\","
    echo "  \"machine\": \"$(nproc) cores\","
    echo "  \"targets\": ["
    for i in "${!results[@]}"; do
        sep=","
        [ "$i" -eq $((${#results[@]} - 1)) ] && sep=""
        echo "    ${results[$i]}$sep"
    done
    echo "  ]"
    echo "}"
} > bench/results/fuzz.json
exit "$failed"
