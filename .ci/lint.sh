#!/usr/bin/env bash
# Lint and format checks of the project's other languages: the dashboard's
# JavaScript and the browser test (eslint's recommended rules, prettier at
# .prettierrc.json's width), with the tools pinned in tests/browser (`npm ci`
# there, as .ci/run does, installs them).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=tests/browser/node_modules/.bin
[ -x "$bin/eslint" ] || (cd tests/browser && npm ci --no-audit --no-fund)
js=(assets/dashboard tests/browser/dashboard.mjs tests/browser/eslint.config.js)
"$bin/eslint" -c tests/browser/eslint.config.js "${js[@]}"
"$bin/prettier" --check "${js[@]}"
