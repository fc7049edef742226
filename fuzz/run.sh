#!/usr/bin/env bash
# Builds the fuzz targets with libFuzzer's coverage instrumentation on the stable toolchain (the
# flags cargo-fuzz passes, without a sanitizer) and runs each one over its corpus.
#   fuzz/run.sh [SECONDS_PER_TARGET] [TARGET ...]     (default: 60 s, every target)
# A crash is a panic, an abort, more than 30 s on one input (-timeout) or more than 3 GiB
# (-rss_limit_mb); its input is written to fuzz/artifacts/TARGET/ and the script fails.
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-60}"; shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(audio vhead model onnx vcurve glb style arkit vrm)
export CARGO_TARGET_DIR="${VOCA_FUZZ_TARGET_DIR:-$HOME/.cache/bevy_voca/fuzz-target}"
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
  -Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
  -Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing"
# an explicit --target keeps the instrumentation out of build scripts and proc macros
target="$(rustc -vV | sed -n 's/^host: //p')"
cargo build --release --locked --target "$target" $(printf -- '--bin %s ' "${targets[@]}")
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t" "$CARGO_TARGET_DIR/work/$t"
  # new inputs go to a scratch folder; the committed corpus stays as it is
  "$CARGO_TARGET_DIR/$target/release/$t" "$CARGO_TARGET_DIR/work/$t" "corpus/$t" \
    -max_total_time="$seconds" -timeout=30 -rss_limit_mb=3072 -malloc_limit_mb=3072 \
    -artifact_prefix="artifacts/$t/" -print_final_stats=1 2>&1 | tee "$CARGO_TARGET_DIR/work/$t.log" | grep -E "^(#[0-9]+\s+DONE|stat::number_of_executed_units|==[0-9]+==|SUMMARY|.*panicked)" || true
  if ls "artifacts/$t"/crash-* "artifacts/$t"/timeout-* "artifacts/$t"/oom-* >/dev/null 2>&1; then
    echo "fuzz: $t found a crash: fuzz/artifacts/$t/"; exit 1
  fi
done
