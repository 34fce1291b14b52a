#!/usr/bin/env bash
# Start the Lashless process set for one scenario, record every tick, tear it all down.
#
#   scripts/launch.sh [--clock realtime|lockstep] [--scenario NAME] [--duration S]
#                     [--namespace NS] [--out DIR]
#                     [--compensation adaptive|paper|inverse|pi-p|none] [--backlash RAD]
#                     [--backlash-drift-to RAD] [--encoder-counts N]
#                     [--encoder-noise RAD] [--noise-seed N] [--sensor-delay TICKS]
#                     [--freq HZ] [--amplitude RAD] [--rate HZ]
#                     [--standbys] [--cpus LIST] [--fifo PRIO|auto|off]
#                     [--wait event|spin|spin-then-block] [--spin-us US]
#                     [--misses EVENTS.csv] [--mcap] [--plant "CMD"]
#
# Default: the nominal scenario on the wall clock at 1 kHz, with controller instances
# contact-a (linear) and backlash-a (adaptive: the online gap estimate and soft landing;
# `--compensation paper` runs the paper's literal strategy); --standbys adds hot standbys contact-b and
# backlash-b for `lashctl swap`. --cpus pins every process (taskset -c LIST), --fifo
# runs them SCHED_FIFO at PRIO (chrt); the default `auto` uses priority 50 where that is
# permitted (root or CAP_SYS_NICE) and the wait strategy sleeps, `off` never (the README's
# latency table shows why: misses fall ~50x on a loaded machine). lockstep is deterministic
# and bit-identical to `lashctl sim`. --wait sets how the processes on the critical path
# (plant, supervisor, controllers) wait for samples (default event; the README's latency
# table compares them); the reference and the recorder always sleep until notified.
# --misses injects the deadline misses of a recorded run's events.csv into the plant
# (lockstep replays it bit for bit like `lashctl sim --misses`).
# --plant "CMD" runs CMD in place of plant-proc (a hardware driver, or the Python
# template drivers/python/plant.py), with the arguments every plant gets appended:
# --namespace NS --config DIR/run.toml --clock CLOCK.
#
# Writes DIR/trace.csv (one row per tick), DIR/metrics.json (docs/architecture.md §5), DIR/events.csv,
# DIR/run.toml (the resolved configuration every process ran) and DIR/logs/*.log; with
# --mcap also DIR/run.mcap, every topic as an MCAP recording (Foxglove, PlotJuggler).
# Ctrl-C stops every process cleanly; nothing of the loop is left behind.
# LASHLESS_BIN_DIR=DIR uses prebuilt binaries instead of building with cargo.
# Exit codes: 0 success, 2 bad input, 1 a process failed, 130/143 interrupted.
# (Started in the background by a non-interactive shell, SIGINT is ignored; use SIGTERM.)
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
clock=realtime namespace=default out="$root/out/latest" standbys=0 cpus="" fifo=auto misses="" mcap=0 plant_cmd=""

wait_args=()
scenario_args=()

usage() { sed -n '2,33p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
need() { [ $# -ge 2 ] || { echo "launch.sh: $1 needs a value" >&2; exit 2; }; }
while [ $# -gt 0 ]; do
  case "$1" in
    --clock) need "$@"; clock=$2; shift 2 ;;
    --namespace) need "$@"; namespace=$2; shift 2 ;;
    --out) need "$@"; out=$2; shift 2 ;;
    --standbys) standbys=1; shift ;;
    --mcap) mcap=1; shift ;;
    --cpus) need "$@"; cpus=$2; shift 2 ;;
    --misses) need "$@"; misses=$2; shift 2 ;;
    --plant) need "$@"; plant_cmd=$2; shift 2 ;;
    --fifo) need "$@"; fifo=$2; shift 2 ;;
    --wait|--spin-us) need "$@"; wait_args+=("$1" "$2"); shift 2 ;;
    --scenario|--duration|--compensation|--backlash|--backlash-drift-to|--encoder-counts|--encoder-noise|--noise-seed|--sensor-delay|--freq|--amplitude|--rate)
      need "$@"; scenario_args+=("$1" "$2"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "launch.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$clock" in lockstep|realtime) ;; *) echo "launch.sh: --clock $clock is invalid: use lockstep or realtime" >&2; exit 2 ;; esac
if ! [[ "$namespace" =~ ^[A-Za-z0-9_-]{1,38}$ ]]; then
  echo "launch.sh: --namespace \"$namespace\" is invalid: use 1-38 characters from A-Z, a-z, 0-9, '-' and '_'" >&2
  exit 2
fi

set -- ${wait_args[@]+"${wait_args[@]}"}
while [ $# -gt 0 ]; do
  case "$1" in
    --wait) case "$2" in event|spin|spin-then-block) ;; *)
      echo "launch.sh: --wait ${2:0:200} is invalid: use event, spin or spin-then-block" >&2; exit 2 ;; esac ;;
    --spin-us) if ! [[ "$2" =~ ^[0-9]+([.][0-9]+)?$ ]]; then
      echo "launch.sh: --spin-us ${2:0:200} is invalid: use a number of microseconds >= 0" >&2; exit 2; fi ;;
  esac
  shift 2
done
if [ -n "$cpus" ] && ! taskset -c "$cpus" true 2>/dev/null; then
  echo "launch.sh: --cpus ${cpus:0:200} is invalid: this machine has CPUs $(cat /sys/devices/system/cpu/online 2>/dev/null || echo "0-$(( $(nproc) - 1 ))")" >&2
  exit 2
fi
if [ -n "$plant_cmd" ]; then
  read -r -a plant_words <<< "$plant_cmd"
  if [ "${#plant_words[@]}" -eq 0 ] || ! command -v "${plant_words[0]}" >/dev/null 2>&1; then
    echo "launch.sh: --plant \"$plant_cmd\": cannot run \"${plant_words[0]:-}\" (not found or not executable); nothing was started" >&2
    exit 1
  fi
  [ -n "$misses" ] && { echo "launch.sh: --misses is plant-proc's; it cannot be given with --plant" >&2; exit 2; }
fi
if [ -n "$misses" ]; then
  [ -f "$misses" ] && [ -r "$misses" ] || { echo "launch.sh: --misses $misses: no such readable file" >&2; exit 2; }
  misses="$(cd "$(dirname "$misses")" && pwd)/$(basename "$misses")"
fi

spinning=0
for w in ${wait_args[@]+"${wait_args[@]}"}; do case "$w" in spin|spin-then-block) spinning=1 ;; esac; done
case "$fifo" in
  off|0) fifo="" ;;
  auto) fifo=""
    if [ "$clock" = realtime ] && [ "$spinning" = 0 ] && chrt -f 50 true 2>/dev/null; then fifo=50; fi ;;
  *) if ! [[ "$fifo" =~ ^[0-9]+$ ]] || [ "$fifo" -lt 1 ] || [ "$fifo" -gt 99 ]; then
       echo "launch.sh: --fifo $fifo is invalid: use a priority 1-99, auto or off" >&2; exit 2
     fi ;;
esac

if [ -n "${LASHLESS_BIN_DIR:-}" ]; then
  bin=$LASHLESS_BIN_DIR
else
  (cd "$root" && cargo build --release --workspace --bins -q)
  bin="$root/target/release"
fi

# Every process runs this one resolved configuration, so the run can be reproduced
# bit for bit with `lashctl sim --config run.toml`. Resolved (and so validated) before
# anything in DIR is touched: bad input leaves DIR as it was.
resolved=$(mktemp "${TMPDIR:-/tmp}/lashless-run.XXXXXX.toml")
if ! "$bin/lashctl" scenario ${scenario_args[@]+"${scenario_args[@]}"} --out "$resolved"; then
  rm -f "$resolved"
  exit 2
fi
# A previous run's results are set aside, not deleted: if this run fails to start they
# come back (and this start's logs go to DIR/failed-start/); once its first tick is
# recorded they are dropped.
results=(trace.csv metrics.json events.csv run.mcap run.toml logs)
aside="$out/.previous-run"
mkdir -p "$out"
rm -rf "$aside" "$out/.recorder-ready"
for f in "${results[@]}"; do
  if [ -e "$out/$f" ]; then mkdir -p "$aside"; mv "$out/$f" "$aside/"; fi
done
started=0
mkdir -p "$out/logs"
mv "$resolved" "$out/run.toml"
cfg=(--namespace "$namespace" --config "$out/run.toml")
# Called on every way out: a start that never recorded a tick gives DIR back.
settle_results() {
  [ "$started" = 1 ] && { rm -rf "$aside"; return 0; }
  rm -rf "$out/failed-start"
  mkdir -p "$out/failed-start"
  for f in "${results[@]}"; do [ -e "$out/$f" ] && mv "$out/$f" "$out/failed-start/"; done
  if [ -d "$aside" ]; then
    mv "$aside"/* "$out/" 2>/dev/null || true
    rmdir "$aside" 2>/dev/null || true
    echo "launch.sh: the run did not start; the previous results in $out are kept, this start's logs are in $out/failed-start/logs" >&2
  fi
}
# The run has started once the recorder wrote its first row.
check_started() {
  [ "$started" = 1 ] && return 0
  if [ "$(head -c 4096 "$out/trace.csv" 2>/dev/null | wc -l)" -ge 2 ]; then
    started=1
    rm -rf "$aside"
  fi
}

pids=()
names=()
wrap=()
[ -n "$cpus" ] && wrap+=(taskset -c "$cpus")
[ -n "$fifo" ] && wrap+=(chrt -f "$fifo")
start() { # name, command...
  local name=$1; shift
  ${wrap[@]+"${wrap[@]}"} "$@" >"$out/logs/$name.log" 2>&1 &
  pids+=($!)
  names+=("$name")
}

alive() { local n=0 p; for p in "${pids[@]}"; do kill -0 "$p" 2>/dev/null && n=$((n + 1)); done; echo $n; }

teardown() { # stop whatever still runs: TERM, then KILL after 5 s
  local p i
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for i in $(seq 50); do [ "$(alive)" -eq 0 ] && break; sleep 0.1; done
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  # Removes what a killed process left, and iceoryx2's per-prefix node counter.
  "$bin/lashctl" cleanup --namespace "$namespace" >/dev/null 2>&1 || true
}

interrupted() {
  trap '' INT TERM
  echo "launch.sh: interrupted; stopping the process set" >&2
  teardown
  check_started
  settle_results
  [ "$started" = 1 ] && echo "launch.sh: partial trace in $out/trace.csv" >&2
  exit "$1"
}
trap 'interrupted 130' INT
trap 'interrupted 143' TERM

# The recorder subscribes first, so it sees tick 0.
gaps=()
[ "$clock" = realtime ] && gaps=(--allow-gaps)
[ "$mcap" = 1 ] && gaps+=(--mcap "$out/run.mcap")
start recorder "$bin/lashctl" record "${cfg[@]}" ${gaps[@]+"${gaps[@]}"} --out "$out/trace.csv" --metrics "$out/metrics.json" \
  --events "$out/events.csv" --ready-file "$out/.recorder-ready"
for i in $(seq 100); do [ -e "$out/.recorder-ready" ] && break; sleep 0.05; done
[ -e "$out/.recorder-ready" ] || { echo "launch.sh: the recorder did not start (see $out/failed-start/logs/recorder.log)" >&2; teardown; settle_results; exit 1; }
rm -f "$out/.recorder-ready"

clk=(--clock "$clock" ${wait_args[@]+"${wait_args[@]}"})
ref=(--clock "$clock")
start contact-a "$bin/controller-proc" "${cfg[@]}" "${clk[@]}" --slot contact --instance contact-a
start backlash-a "$bin/controller-proc" "${cfg[@]}" "${clk[@]}" --slot backlash --instance backlash-a
if [ "$standbys" = 1 ]; then
  start contact-b "$bin/controller-proc" "${cfg[@]}" "${clk[@]}" --slot contact --instance contact-b
  start backlash-b "$bin/controller-proc" "${cfg[@]}" "${clk[@]}" --slot backlash --instance backlash-b
fi
start reference "$bin/reference-proc" "${cfg[@]}" "${ref[@]}"
start supervisor "$bin/supervisor-proc" "${cfg[@]}" "${clk[@]}"
plant_args=()
[ -n "$misses" ] && plant_args=(--misses "$misses")
if [ -n "$plant_cmd" ]; then
  # The command's own words, then what every plant is given (not --wait: a driver of
  # another kind need not know plant-proc's wait strategies).
  start plant "${plant_words[@]}" "${cfg[@]}" --clock "$clock"
  # A command that exits at once (a bad interpreter, a missing module) never started.
  for i in $(seq 10); do kill -0 "${pids[-1]}" 2>/dev/null || break; sleep 0.1; done
  if ! kill -0 "${pids[-1]}" 2>/dev/null; then
    code=0; wait "${pids[-1]}" 2>/dev/null || code=$?
    if [ "$code" -ne 0 ]; then
      echo "launch.sh: the plant command \"$plant_cmd\" did not start (exit $code):" >&2
      tail -5 "$out/logs/plant.log" >&2
      teardown
      settle_results
      exit 1
    fi
  fi
else
  start plant "$bin/plant-proc" "${cfg[@]}" "${clk[@]}" ${plant_args[@]+"${plant_args[@]}"}
fi

began=$(date +%s.%N)
# Watch every process: the run ends when the recorder has the last tick. A failing
# plant, supervisor, reference or recorder ends it early (its exit code decides ours: 2
# stays bad input); a controller instance that dies does not — the supervisor fails its
# slot over and the loop runs on — but the run still ends with exit 1 and names it.
declare -A status=()
rc=0 fatal=0
collect() { # note the exit code of every process that has ended; the first failure is ours
  local idx code
  for idx in "${!pids[@]}"; do
    [ -n "${status[$idx]:-}" ] && continue
    kill -0 "${pids[$idx]}" 2>/dev/null && continue
    code=0
    wait "${pids[$idx]}" 2>/dev/null || code=$?
    status[$idx]=$code
    [ "$code" -eq 0 ] && continue
    [ "$rc" -eq 0 ] && rc=$code
    case "${names[$idx]}" in
      contact-*|backlash-*) echo "launch.sh: ${names[$idx]} exited with $code; the loop runs on" >&2 ;;
      *) fatal=1 ;;
    esac
  done
}
while :; do
  collect
  check_started
  [ -n "${status[0]:-}" ] && break                       # the recorder finished
  [ "$fatal" -ne 0 ] && break                            # the loop itself failed
  sleep 0.05
done
ended=$(date +%s.%N)
# The others end by themselves after the last tick; give them a moment, then stop them.
for i in $(seq 50); do [ "$(alive)" -eq 0 ] && break; sleep 0.1; done
collect
teardown
trap - INT TERM
check_started
settle_results

if [ "$rc" -ne 0 ]; then
  failed=()
  for idx in "${!pids[@]}"; do
    if [ "${status[$idx]:-0}" -ne 0 ]; then failed+=("${names[$idx]} (exit ${status[$idx]})"); fi
  done
  logdir="$out/logs"
  [ "$started" = 1 ] || logdir="$out/failed-start/logs"
  echo "launch.sh: the run failed: ${failed[*]:-unknown}; logs in $logdir" >&2
  for f in "$logdir"/*.log; do grep -h "error" "$f" >&2 || true; done
  [ "$rc" -eq 2 ] && exit 2
  exit 1
fi
ticks=$(($(wc -l <"$out/trace.csv") - 1))
wall=$(awk -v a="$began" -v b="$ended" 'BEGIN { printf "%.2f", b - a }')
echo "lashless: $ticks ticks ($clock) in ${wall}s wall, namespace $namespace"
sed -n 's/^ *"\(rms_error\|max_error\|impacts\|mean_impact_velocity\|max_impact_velocity\|torque_variation\)": \(.*\),\{0,1\}$/  \1 = \2/p' "$out/metrics.json" | sed 's/,$//'
sed -n 's/^ *"\(deadline_misses\|failovers\|swaps\)": \(.*\),\{0,1\}$/  \1 = \2/p' "$out/metrics.json" | sed 's/,$//'
echo "  trace: $out/trace.csv  metrics: $out/metrics.json  events: $out/events.csv$( [ "$mcap" = 1 ] && echo "  recording: $out/run.mcap")"
