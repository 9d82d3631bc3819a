#!/usr/bin/env bash
# Bounded fuzzing of the parsers with cargo-fuzz (libFuzzer). The machine has only
# a stable toolchain; libFuzzer's -Z flags are enabled with RUSTC_BOOTSTRAP=1.
# Each target runs FUZZ_SECONDS (default 20) from the kept seed corpus in
# fuzz/corpus/<target> (new inputs go to a scratch folder, not the repo), with a
# per-input timeout (-timeout=10 s) and a memory limit (-rss_limit_mb=2048,
# -malloc_limit_mb=2048): a panic, a hang or an unbounded allocation fails CI
# and leaves the reproducer in fuzz/artifacts/<target>/.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
export RUSTC_BOOTSTRAP=1
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "== installing cargo-fuzz from crates.io"
  # Three tries: a registry hiccup should not fail CI.
  for try in 1 2 3; do
    cargo install --locked cargo-fuzz && break
    [ "$try" = 3 ] && exit 1
    sleep 10
  done
fi
seconds="${FUZZ_SECONDS:-20}"
echo "== cargo fuzz build (sanitizer none: safe Rust; libFuzzer coverage only)"
cargo fuzz build -s none -O
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
for target in model motion job; do
  mkdir -p "$scratch/$target"
  echo "== fuzz $target for ${seconds} s (corpus fuzz/corpus/$target)"
  if ! cargo fuzz run -s none -O "$target" "$scratch/$target" "corpus/$target" -- \
      -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=2048 \
      -max_len=65536 -print_final_stats=1 >"$scratch/$target.log" 2>&1; then
    grep -A3 "panicked at" "$scratch/$target.log" | head -8 >&2 || true
    tail -40 "$scratch/$target.log" >&2
    echo "== fuzz $target FAILED: reproducer in fuzz/artifacts/$target/" >&2
    exit 1
  fi
  grep -E "^(#[0-9]+\s+DONE|Done [0-9]+ runs|stat::number_of_executed_units)" "$scratch/$target.log" | tail -2 || true
  echo "== fuzz $target: no crash, hang or memory blow-up"
done
