#!/usr/bin/env bash
# make demo: the whole node graph on the default Pareh-sar valve-degradation scenario (SYNTHETIC
# data from our simulator, not plant data): SMC in lockstep with a recorded rosbag2, then the
# tuned PI with model feedforward (what plants run), then the plant's PID, then a side-by-side
# summary.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
. ./env.sh
OUT="${1:-out/demo}"
SCENARIO="${HRSG_DEMO_SCENARIO:-pareh_sar_valve_degradation_1h}"
rm -rf "$OUT/smc" "$OUT/pi-ff" "$OUT/pid" "$OUT/bag_smc" "$OUT/summary.md"
mkdir -p "$OUT"
echo "demo: scenario $SCENARIO (synthetic), controller smc, lockstep, recording $OUT/bag_smc"
hrsg run --scenario "$SCENARIO" --controller smc --mode lockstep --record "$OUT/bag_smc" --out "$OUT/smc"
echo "demo: same scenario with the tuned PI + model feedforward (pi-ff, what plants run)"
hrsg run --scenario "$SCENARIO" --controller pi-ff --mode lockstep --out "$OUT/pi-ff"
echo "demo: same scenario with the plant's PID baseline"
hrsg run --scenario "$SCENARIO" --controller pid --mode lockstep --out "$OUT/pid"
python -m hrsg_bringup.compare "$OUT/smc" "$OUT/pi-ff" "$OUT/pid" | tee "$OUT/summary.md"
echo "demo: outputs in $OUT (metrics.json, trace.csv, *.png per run; rosbag2 in $OUT/bag_smc)"
