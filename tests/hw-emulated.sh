#!/usr/bin/env bash
# Runs a command with the emulated hardware of configs/hw-emulated.toml up on 127.0.0.1, then
# stops the emulators:
#   netft-emulator (RDT/UDP, port 49152), fed the load-cell reading on 49153,
#   tests/python/deoxys_emulator.py (ZeroMQ PUB 5556 / SUB 5555) with sim-rig behind it.
#
#   tests/hw-emulated.sh [COMMAND ...]    default: seebelow run configs/hw-emulated.toml
#
# Needs a build (`cargo build --workspace`, or SEEBELOW_BIN=target/release) and .venv
# (`.ci/run` makes it; or SEEBELOW_PYTHON). The scan (runs/scan-source/scan.ply) is recorded
# first when it is missing. The emulators' output and the deoxys message log go to
# $SEEBELOW_EMULATOR_LOGS (default: a temporary directory, printed); DEOXYS_EMULATOR_ARGS
# adds options to the deoxys emulator (e.g. `--policy-rate-hz 250` with robot.goal_rate_hz).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${SEEBELOW_BIN:-target/debug}
python=${SEEBELOW_PYTHON:-.venv/bin/python}
logs=${SEEBELOW_EMULATOR_LOGS:-$(mktemp -d)}
mkdir -p "$logs"
[ "$#" -gt 0 ] || set -- seebelow run configs/hw-emulated.toml
[ "$1" = seebelow ] && { shift; set -- "$bin/seebelow" "$@"; }

if [ ! -f runs/scan-source/scan.ply ]; then
  "$bin/seebelow" run configs/sim-hemisphere.toml --set experiment.palpations=1 --out runs/scan-source >/dev/null
fi

"$bin/netft-emulator" --port 49152 --rate-hz 1000 --feed-port 49153 >"$logs/netft.out" 2>&1 &
netft=$!
"$python" tests/python/deoxys_emulator.py --plant sim --rig "$bin/sim-rig" \
  --rig-config configs/sim-hemisphere.toml --feed 127.0.0.1:49153 --state-hz 500 \
  --log "$logs/deoxys.jsonl" ${DEOXYS_EMULATOR_ARGS:-} >"$logs/deoxys.out" 2>&1 &
deoxys=$!
trap 'kill $netft $deoxys 2>/dev/null || true; wait 2>/dev/null || true' EXIT

for _ in $(seq 100); do
  grep -q "^ready" "$logs/deoxys.out" && grep -q "^listening" "$logs/netft.out" && break
  sleep 0.1
done
grep -q "^ready" "$logs/deoxys.out" || { cat "$logs/deoxys.out" >&2; exit 1; }
echo "emulators up: netft-emulator pid $netft, deoxys-emulator pid $deoxys; logs in $logs" >&2
"$@"
