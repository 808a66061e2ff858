#!/usr/bin/env bash
# Installs the pinned tools stopgo's builds and tests need, only where missing.
#   scripts/tools.sh          wasm32 target, wasm-bindgen-cli, Chromium + ChromeDriver
#   scripts/tools.sh --trunk  also trunk (scripts/test.sh builds the explorer with it too)
#   and, where the nightly toolchain is installed, cargo-fuzz
set -euo pipefail

WASM_BINDGEN=0.2.130   # must equal the wasm-bindgen crate pinned in Cargo.toml
TRUNK=0.21.14          # newest trunk that builds on rustc 1.95
CARGO_FUZZ=0.13.1      # cargo fuzz (libFuzzer) for scripts/test.sh's fuzz step; runs on nightly

log() { printf '[tools] %s\n' "$*" >&2; }

if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
  log "adding rustup target wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi

if ! { command -v chromium && command -v chromedriver; } >/dev/null 2>&1; then
  log "installing Debian chromium + chromium-driver"
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends chromium chromium-driver
fi

if [ "$(wasm-bindgen --version 2>/dev/null)" != "wasm-bindgen $WASM_BINDGEN" ]; then
  log "installing wasm-bindgen-cli $WASM_BINDGEN (about 5 minutes)"
  # no --locked: its lockfile pins a crate version the registry mirror does not serve
  cargo install wasm-bindgen-cli --version "$WASM_BINDGEN" --force
fi

if [ "${1:-}" = "--trunk" ] && [ "$(trunk --version 2>/dev/null)" != "trunk $TRUNK" ]; then
  log "installing trunk $TRUNK (about 13 minutes)"
  cargo install trunk --version "$TRUNK" --locked --force
fi

if rustup run nightly rustc --version >/dev/null 2>&1 \
  && [ "$(cargo fuzz --version 2>/dev/null)" != "cargo-fuzz $CARGO_FUZZ" ]; then
  log "installing cargo-fuzz $CARGO_FUZZ (about 3 minutes)"
  cargo install cargo-fuzz --version "$CARGO_FUZZ" --locked --force
fi
