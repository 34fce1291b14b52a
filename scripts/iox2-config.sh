#!/usr/bin/env bash
# Point iceoryx2's own CLI (`iox2`, crate iceoryx2-cli 0.10) at one Lashless namespace.
#
#   scripts/iox2-config.sh NS                 print the iceoryx2 config (TOML) of namespace NS
#   scripts/iox2-config.sh NS IOX2-ARGS...    run `iox2 IOX2-ARGS...` against namespace NS
#
# Each namespace's files carry the prefix `lashless_<NS>_` (shared/src/ipc.rs), and iox2
# has no flag or environment variable for a config file: it reads the first of
# ./config/iceoryx2.toml, ~/.config/iceoryx2/iceoryx2.toml, /etc/iceoryx2/iceoryx2.toml.
# The second form therefore runs iox2 in a throw-away directory holding
# config/iceoryx2.toml, so no config file is left anywhere (in particular not in this
# repository's config/). Every other setting keeps iceoryx2's default, as in
# `Config::default()` on the Rust side.
#
# Example: scripts/iox2-config.sh default service list
# Exit codes: 2 bad namespace, otherwise iox2's.
set -euo pipefail

if [ $# -lt 1 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
  sed -n '2,15p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
  [ $# -ge 1 ] && exit 0
  exit 2
fi
ns=$1
shift
if ! [[ "$ns" =~ ^[A-Za-z0-9_-]{1,38}$ ]]; then
  echo "iox2-config.sh: namespace \"$ns\" is invalid: use 1-38 characters from A-Z, a-z, 0-9, '-' and '_'" >&2
  exit 2
fi

toml() {
  printf '# iceoryx2 config for the Lashless namespace "%s" (scripts/iox2-config.sh)\n' "$ns"
  printf '[global]\nprefix = "lashless_%s_"\n' "$ns"
}

if [ $# -eq 0 ]; then
  toml
  exit 0
fi

dir=$(mktemp -d "${TMPDIR:-/tmp}/lashless-iox2.XXXXXX")
trap 'rm -rf "$dir"' EXIT
mkdir "$dir/config"
toml >"$dir/config/iceoryx2.toml"
cd "$dir"
rc=0
iox2 "$@" || rc=$?
exit "$rc"
