#!/usr/bin/env bash
# ./ptz demo: the simulated rig end to end, through the real protocols.
#   ptztrack-sim serves the default scenario: two GigE Vision cameras (Aravis fake cameras on
#   127.0.0.2/.3), the master's CANopen CiA 402 drives over the UDP frame hub, the slave's Modbus
#   TCP drives. The unmodified ptztrackd runs against it with config/sim.toml; ptztrack-ctl watches
#   its TRACK output and prints the simulator's true range beside the measured one, then a summary.
#   Everything runs in a private network namespace (tools/netns.sh).
# usage: tools/demo.sh BUILD_DIR [--duration S]   (default 60 s of tracking)
set -euo pipefail
build="$(cd "$1" && pwd)"; shift
duration=60
if [[ "${1:-}" == "--duration" ]]; then duration="$2"; shift 2; fi
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
scenario="$root/sim/scenarios/default.toml"
bin="$build/bin"
work="$(mktemp -d /tmp/ptztrack-demo.XXXXXX)"
trap 'rm -rf "$work"' EXIT

# Calibration: the simulator's true rig, so that the summary measures the loop itself
# (ptztrack-calib measures the calibration's own error: docs/calibration.md).
mkdir -p "$root/build/sim"
"$bin/ptztrack-sim-calibration" --scenario "$scenario" --out "$root/build/sim" >/dev/null

echo "== ptztrack-sim (default scenario) + ptztrackd --config config/sim.toml, ${duration} s =="
"$root/tools/netns.sh" bash -c "
  set -e
  '$bin/ptztrack-sim' --scenario '$scenario' --duration $((duration + 20)) --truth '$work/truth.jsonl' \
      > '$work/sim.out' 2> '$work/sim.err' &
  sim=\$!
  for i in \$(seq 1 240); do grep -q 'drive slave_tilt:' '$work/sim.err' && break; sleep 0.5; done
  grep 'ptztrack-sim: \(camera\|drive\)' '$work/sim.err' || { cat '$work/sim.err'; exit 1; }
  '$bin/ptztrackd' --config '$root/config/sim.toml' --duration $duration > '$work/daemon.out' 2> '$work/daemon.err' &
  daemon=\$!
  for i in \$(seq 1 60); do grep -q 'tracking; clients' '$work/daemon.err' && break; sleep 0.5; done
  grep 'tracking; clients' '$work/daemon.err' || { cat '$work/daemon.err'; exit 1; }
  '$bin/ptztrack-ctl' watch --duration $((duration - 1)) --truth '$work/truth.jsonl'
  rc=0; wait \$daemon || rc=\$?
  echo '  daemon (frame arrival -> slave set-point, drops, control):'
  sed 's/^/    /' '$work/daemon.out'
  grep 'fault' '$work/daemon.err' | sed 's/^/  /' || true
  kill -INT \$sim 2>/dev/null || true
  wait \$sim 2>/dev/null || true
  exit \$rc
"
