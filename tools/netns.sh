#!/usr/bin/env bash
# Runs a command inside a private network namespace whose loopback carries the simulator's camera
# addresses (127.0.0.2 and up), so that several Aravis fake cameras can each bind their own address.
# No root needed: `unshare -rn` maps the caller to root in a new user + network namespace. Run as
# root, only the network namespace is new (`unshare -n`): the daemon keeps the real root's right
# to SCHED_FIFO, which a user namespace refuses (docs/daemon.md#real-time-priorities).
#
#   tools/netns.sh [-n COUNT] -- COMMAND [ARGS...]
#   tools/netns.sh bash -c 'build/bin/ptztrack-sim --scenario sim/scenarios/default.toml & sleep 3; arv-tool-0.8'
#
# COUNT extra addresses 127.0.0.2 .. 127.0.0.(COUNT+1) are added to lo (default 4).
# Everything the command starts (simulator, daemon, arv-tool-0.8) must run inside the same
# namespace: it is gone when the command exits.
set -euo pipefail
count=4
if [[ "${1:-}" == "-n" ]]; then
  count="$2"
  shift 2
fi
[[ "${1:-}" == "--" ]] && shift
if (($# == 0)); then
  sed -n '2,12p' "$0" >&2
  exit 64
fi
if [[ "${PTZ_NETNS_INSIDE:-}" != "1" ]]; then
  if [[ "$(id -u)" == "0" ]] && unshare -n true 2>/dev/null; then
    exec unshare -n env PTZ_NETNS_INSIDE=1 "$0" -n "$count" -- "$@"
  fi
  exec unshare -rn env PTZ_NETNS_INSIDE=1 "$0" -n "$count" -- "$@"
fi
ip link set lo up
for ((i = 2; i < 2 + count; ++i)); do
  ip addr add "127.0.0.$i/8" dev lo 2>/dev/null || true
done
exec "$@"
