#!/usr/bin/env bash
# Bounded coverage-guided fuzzing of the parsers (libFuzzer, via libfuzzer-sys,
# on the stable toolchain). The fuzz workspace (fuzz/) builds into this
# repository's target directory with .ci/fuzz-rustc as the compiler wrapper: the
# service's library, its engines crate and the targets get libFuzzer's coverage
# instrumentation and debug assertions (fuzz/Cargo.toml's profile overrides),
# while every dependency compiles exactly as in `cargo test --release` and is
# reused from it. That is what cargo-fuzz's `--sanitizer none` mode builds,
# minus installing cargo-fuzz and building all dependencies a second time; safe
# Rust needs no sanitizer.
# Each target runs FUZZ_SECONDS (default 20; the three at once) from the kept
# seed corpus in fuzz/corpus/<target> (new inputs go to a scratch folder, not
# the repo), with a per-input timeout (-timeout=10 s) and a memory limit
# (-rss_limit_mb=2048, -malloc_limit_mb=2048): a panic, a hang or an unbounded
# allocation fails CI and leaves the reproducer in fuzz/artifacts/<target>/.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root/fuzz"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
export RUSTC_WRAPPER="$root/.ci/fuzz-rustc"
seconds="${FUZZ_SECONDS:-20}"
# Every crate both workspaces build must resolve to the same version and
# features, or its artifact is not reused and the fuzz build compiles it again
# (a dev-dependency added to Cargo.toml and not to fuzz/Cargo.toml does that).
tree() { cargo tree --locked -e normal,build,dev --prefix none --no-dedupe -f '{p} {f}' \
  | sed 's/ (.*)//' | sort -u; }
service=$( (cd "$root" && tree) )
fuzz=$(tree)
drift=$(comm -13 <(echo "$service") <(echo "$fuzz") \
  | awk 'NR==FNR { have[$1] = 1; next } ($1 in have)' <(echo "$service") -)
if [ -n "$drift" ]; then
  echo "error: fuzz/Cargo.toml resolves these crates unlike Cargo.toml (list the service's" >&2
  echo "dev-dependencies there too, with the same features):" >&2
  echo "$drift" >&2
  exit 1
fi
# Likewise every dependency's profile override must be the service's.
python3 - "$root/Cargo.toml" Cargo.toml <<'EOF'
import sys, tomllib
def overrides(path):
    with open(path, "rb") as f:
        packages = tomllib.load(f).get("profile", {}).get("release", {}).get("package", {})
    return {k: v for k, v in packages.items() if k not in ("musclefeas", "musclefeas-engines", "musclefeas-fuzz")}
service, fuzz = (overrides(p) for p in sys.argv[1:])
if service != fuzz:
    sys.exit(f"error: [profile.release.package.*] differ: Cargo.toml {service}, fuzz/Cargo.toml {fuzz}")
EOF
echo "== building the fuzz targets (instrumented: musclefeas and the targets)"
cargo build --release --locked --bins
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
# The targets run at once (each in its own process, FUZZ_SECONDS of wall time):
# on CI's two cores that is ~40 s less than one after another.
targets=(model motion job)
pids=()
for target in "${targets[@]}"; do
  mkdir -p "$scratch/$target" "artifacts/$target"
  echo "== fuzz $target for ${seconds} s (corpus fuzz/corpus/$target)"
  "$CARGO_TARGET_DIR/release/$target" "$scratch/$target" "corpus/$target" \
    -artifact_prefix="artifacts/$target/" -max_total_time="$seconds" -timeout=10 \
    -rss_limit_mb=2048 -malloc_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
    >"$scratch/$target.log" 2>&1 &
  pids+=($!)
done
failed=0
for i in "${!targets[@]}"; do
  target=${targets[$i]}
  if ! wait "${pids[$i]}"; then
    grep -A3 "panicked at" "$scratch/$target.log" | head -8 >&2 || true
    tail -40 "$scratch/$target.log" >&2
    echo "== fuzz $target FAILED: reproducer in fuzz/artifacts/$target/" >&2
    failed=1
    continue
  fi
  grep -E "^(#[0-9]+\s+DONE|Done [0-9]+ runs|stat::number_of_executed_units)" "$scratch/$target.log" | tail -2 || true
  if ! grep -qE "^#[0-9]+\s+INITED .*cov: [1-9]" "$scratch/$target.log"; then
    tail -20 "$scratch/$target.log" >&2
    echo "== fuzz $target: no coverage (not instrumented?)" >&2
    failed=1
    continue
  fi
  echo "== fuzz $target: no crash, hang or memory blow-up"
done
exit "$failed"
