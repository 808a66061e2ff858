#!/usr/bin/env bash
# The main job, end to end, on the built-in data: `stopgo demo` (extra arguments are passed on,
# e.g. --budget 0.2 or --full), then the explorer bundle. Installs what is missing first.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/tools.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/stopgo-target}"
cargo build --release -p stopgo --locked
# The IDM fit uses the NGSIM platoons only when named; this script names them when present.
ngsim="${STOPGO_SHARED:-../shared}/data/ngsim/ngsim_platoons_speed_acc_spacing.csv"
extra=()
if [[ -f "$ngsim" ]]; then
  echo "demo.sh: IDM fit also uses $ngsim (--ngsim)"
  extra=(--ngsim "$ngsim")
fi
"$CARGO_TARGET_DIR/release/stopgo" demo "${extra[@]}" "$@"
scripts/build-web.sh
