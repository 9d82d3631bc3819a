#!/usr/bin/env bash
# Lint and format checks of the project's other languages:
# - the dashboard's JavaScript and the browser test (eslint's recommended
#   rules, prettier at .prettierrc.json's width), with the tools pinned in
#   tests/browser (`npm ci` there, as .ci/run does, installs them);
# - the Python package in python/: ruff's lint and format checks (rules and
#   line length in python/pyproject.toml), and its wheel, built with
#   `python -m build` from a copy of python/ (so no build/ is left in the tree)
#   and checked to hold py.typed and the service's version (Cargo.toml's).
#   ruff and build are pinned and installed from PyPI into target/lint-venv;
# - the Rust library's layering: no import cycle between the files of src/
#   (.ci/import-cycles.py).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 .ci/import-cycles.py
bin=tests/browser/node_modules/.bin
[ -x "$bin/eslint" ] || (cd tests/browser && npm ci --no-audit --no-fund)
js=(assets/dashboard tests/browser/dashboard.mjs tests/browser/eslint.config.js)
"$bin/eslint" -c tests/browser/eslint.config.js "${js[@]}"
"$bin/prettier" --check "${js[@]}"

VENV=target/lint-venv
TOOLS=(ruff==0.17.5 build==1.6.1)
if ! cmp -s <(printf '%s\n' "${TOOLS[@]}") "$VENV/tools.txt" 2>/dev/null; then
  "${MUSCLEFEAS_PYTHON:-python3}" -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet "${TOOLS[@]}"
  printf '%s\n' "${TOOLS[@]}" > "$VENV/tools.txt"
fi
"$VENV/bin/ruff" check --no-cache python
"$VENV/bin/ruff" format --check --no-cache python
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cp -r python "$tmp/src"
rm -rf "$tmp/src/build" "$tmp/src/src/"*.egg-info
"$VENV/bin/python" -m build --wheel --outdir "$tmp/dist" "$tmp/src" > "$tmp/build.log" 2>&1 ||
  { cat "$tmp/build.log"; exit 1; }
version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
wheel=$(ls "$tmp/dist/musclefeas-$version-py3-none-any.whl") ||
  { echo "error: no wheel musclefeas-$version (Cargo.toml's version) in: $(ls "$tmp/dist")" >&2; exit 1; }
listing=$("$VENV/bin/python" -m zipfile -l "$wheel")
grep -q 'musclefeas/py.typed' <<<"$listing" ||
  { echo "error: $wheel lacks musclefeas/py.typed" >&2; exit 1; }
echo "== python/: ruff clean; built $(basename "$wheel")"
