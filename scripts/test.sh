#!/usr/bin/env bash
# Every stopgo test: native workspace tests, the wasm32 build of core, browser tests in
# headless Chromium. Installs what is missing first (scripts/tools.sh, pinned versions).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/tools.sh
# Reuse one build directory across checkouts (CI clones afresh; a cold build still fits).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/stopgo-target}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

echo "== native tests"
cargo test --workspace --locked

echo "== stopgo-core for wasm32 (no rayon)"
cargo build -p stopgo-core --target wasm32-unknown-unknown --no-default-features --locked

echo "== browser tests (wasm-bindgen-test in headless Chromium)"
CHROMEDRIVER="$(command -v chromedriver)" cargo test -p stopgo-web --target wasm32-unknown-unknown --locked

echo "== explorer end to end (built page on localhost, Debian chromium via playwright-core)"
scripts/build-web.sh
( cd tests/e2e && npm ci --no-audit --no-fund --silent && node explorer.test.mjs ../../web/dist )
