#!/usr/bin/env bash
# The main job, end to end, on the built-in data, then the explorer bundle. Installs what is
# missing first.
#
#   scripts/demo.sh                 evaluates the shipped models (models/<loss>/): data, IDM fit,
#                                   trigram, 48 test scenarios × 32 rollouts of every method on
#                                   the clean, observed and real I-24 test sets, the what-if
#                                   braking benchmark, Table 2 and a headline
#                                   (`stopgo demo --pretrained`)
#   scripts/demo.sh --from-scratch  trains the four SMART models first, as the shipped ones were
#                                   trained (`stopgo demo`, about an hour on 2 cores)
#
# Other arguments are passed on to `stopgo demo` (e.g. --out DIR, --budget 0.2, --full).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/tools.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/stopgo-target}"
cargo build --release -p stopgo --locked
pretrained=(--pretrained models)
args=()
given=" $* "
for a in "$@"; do
  if [[ "$a" == "--from-scratch" ]]; then
    pretrained=()
  else
    args+=("$a")
  fi
done
# flags given by the caller replace this script's defaults
[[ "$given" == *" --pretrained"* ]] && pretrained=()
shared="${STOPGO_SHARED:-../shared}/data"
extra=()
# The IDM fit uses the NGSIM platoons only when named; this script names them when present.
ngsim="$shared/ngsim/ngsim_platoons_speed_acc_spacing.csv"
if [[ -f "$ngsim" && "$given" != *" --ngsim"* ]]; then
  echo "demo.sh: IDM fit also uses $ngsim (--ngsim)"
  extra+=(--ngsim "$ngsim")
fi
# Real I-24 MOTION trajectories, scored as a separate table (--real-test), when present.
real=()
for f in "$shared/i24/REC_ii_Bhat.json" "$shared/i24/REC_i_RT_LINEAR_ST30.json"; do
  [[ -f "$f" ]] && real+=("$f")
done
if ((${#real[@]})) && [[ "$given" != *" --real-test"* ]]; then
  echo "demo.sh: real I-24 test data ${real[*]} (--real-test)"
  extra+=(--real-test "${real[@]}")
fi
"$CARGO_TARGET_DIR/release/stopgo" demo "${pretrained[@]}" "${extra[@]}" "${args[@]}"
scripts/build-web.sh
