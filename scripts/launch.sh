#!/usr/bin/env bash
# Starts the Lashless process set of one scenario, records every tick and tears it all
# down. `lashctl up` does the work (its --help lists every option); this script only
# builds the binaries when needed, with cargo's progress shown, and runs it.
#
#   scripts/launch.sh [--clock realtime|lockstep] [--namespace NS] [--out DIR]
#                     [SCENARIO OPTIONS, as lashctl sim's] [--standbys] [--mcap] ...
#
# Results go to out/latest in the repository unless --out DIR says otherwise.
# LASHLESS_BIN_DIR=DIR uses prebuilt binaries instead of building with cargo.
# Exit codes: 0 success, 2 bad input, 1 a process failed, 130/143 interrupted.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
if [ -n "${LASHLESS_BIN_DIR:-}" ]; then
  bin=$LASHLESS_BIN_DIR
else
  echo "launch.sh: building the release binaries (cargo build --release --workspace --bins)" >&2
  (cd "$root" && cargo build --release --workspace --bins)
  bin="$root/target/release"
fi
export LASHLESS_OUT="${LASHLESS_OUT:-$root/out/latest}"
exec "$bin/lashctl" up "$@"
