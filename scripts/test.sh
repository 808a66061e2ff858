#!/usr/bin/env bash
# Every stopgo test: native workspace tests, the wasm32 build of core, browser tests in
# headless Chromium, the explorer built both ways (cargo + wasm-bindgen, and trunk). Installs
# what is missing first (scripts/tools.sh --trunk, pinned versions).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/tools.sh --trunk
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
( cd tests/e2e && node hostile.test.mjs ../../web/dist )

echo "== the same page built by trunk (web/Trunk.toml), smoke-tested so that path cannot rot"
trunk_dist="$CARGO_TARGET_DIR/trunk-dist"
( cd web && trunk build --offline --dist "$trunk_dist" )
( cd tests/e2e && E2E_SMOKE=1 E2E_OUT=out/trunk node explorer.test.mjs "$trunk_dist" )

echo "== fuzz: each target for a fixed time (needs nightly and cargo-fuzz)"
fuzz_seconds="${STOPGO_FUZZ_SECONDS:-60}"
if rustup run nightly rustc --version >/dev/null 2>&1 && cargo +nightly fuzz --version >/dev/null 2>&1; then
  (
    cd fuzz
    export CARGO_TARGET_DIR="$CARGO_TARGET_DIR/fuzz"
    for t in $(cargo +nightly fuzz list); do
      # libFuzzer ends with "Done N runs in S second(s)"; a crash fails this script
      cargo +nightly fuzz run "$t" -- -max_total_time="$fuzz_seconds" 2>&1 | grep -E "^Done [0-9]+ runs|ERROR|panicked" | sed "s/^/fuzz $t: /"
    done
  )
else
  echo "notice: nightly toolchain or cargo-fuzz missing: fuzzing skipped (rustup toolchain install nightly; cargo install cargo-fuzz)"
fi
