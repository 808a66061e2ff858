#!/usr/bin/env bash
# Builds the static explorer into web/dist (no trunk needed): wasm32 release build,
# wasm-bindgen, page files and bundled assets. Serve it with any static server, e.g.
#   python3 -m http.server 8000 -d web/dist
# `cd web && trunk build` (web/Trunk.toml) writes the same layout: pkg/stopgo-web{.js,_bg.wasm}.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/stopgo-target}"
# SMART in the page runs on burn-flex by default (about 2x burn-ndarray here) and on
# burn-ndarray with ?backend=ndarray; simd128 kernels come from .cargo/config.toml.
cargo build -p stopgo-web --target wasm32-unknown-unknown --profile wasm-release --locked
rm -rf web/dist && mkdir -p web/dist/pkg
wasm-bindgen --target web --out-name stopgo-web --no-typescript --out-dir web/dist/pkg \
  "$CARGO_TARGET_DIR/wasm32-unknown-unknown/wasm-release/stopgo_web.wasm"
cp web/index.html web/app.js web/worker.js web/smart.js web/style.css web/dist/
cp -r web/assets web/dist/
echo "explorer built in web/dist"
