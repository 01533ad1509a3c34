#!/usr/bin/env bash
# make demo-dcs: the estimators and the SMC beside a (virtual) DCS over secured OPC UA, active
# mode, on the abrupt fault (SYNTHETIC data from our simulator), next to the same cut run
# in-process (= the lockstep graph). Runs in about 2 minutes wall time.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
. ./env.sh
OUT="${1:-out/demo-dcs}"
RATE="${HRSG_DEMO_DCS_RATE:-10}"
PORT="${HRSG_DEMO_DCS_PORT:-4840}"
URL="opc.tcp://127.0.0.1:$PORT/hrsg/"
SETS=(--set duration_s=900 --set warmup_s=100 --set 'fault.phi=[[0, 0.0], [300, 0.0], [300, 0.571]]')
WALL=$(python -c "print(900 / $RATE + 8)")
rm -rf "$OUT/dcs" "$OUT/sim"
mkdir -p "$OUT"
[ -f "$OUT/pki/server/cert.der" ] || hrsg dcs-pki init "$OUT/pki"
echo "demo-dcs: virtual DCS on $URL (abrupt fault 0 -> 0.571 at 300 s, rate $RATE, synthetic)"
hrsg dcs-sim --scenario abrupt_571 "${SETS[@]}" --endpoint "$URL" --pki "$OUT/pki" \
  --rate "$RATE" --permissive --out "$OUT/dcs" > "$OUT/dcs.log" 2>&1 &
DCS=$!
trap 'kill $DCS 2>/dev/null || true' EXIT
hrsg gateway --endpoint "$URL" --pki "$OUT/pki" --mode active --scenario abrupt_571 \
  --rate "$RATE" --duration "$WALL" > "$OUT/gateway.log" 2>&1
wait $DCS
trap - EXIT
echo "demo-dcs: the same cut in-process (equal to the lockstep graph)"
hrsg sim --scenario abrupt_571 "${SETS[@]}" --controller smc --out "$OUT/sim" > /dev/null
python - "$OUT" <<'PY' | tee "$OUT/summary.md"
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
d = json.loads((out / "dcs" / "dcs_summary.json").read_text())
m = json.loads((out / "sim" / "metrics.json").read_text())
print("| SYNTHETIC data, abrupt fault, after warm-up | SMC over OPC UA (active) | lockstep graph |")
print("|---|---|---|")
print(f"| IAE, degC*s | {d['iae_c_s']:.1f} | {m['iae_c_s']:.1f} |")
print(f"| max error, degC | {d['max_error_c']:.2f} | {m['max_abs_err_c']:.2f} |")
print(f"| within +-1 degC | {d['within_1c_pct']:.1f} % | {100 * m['frac_within_1c']:.1f} % |")
print(f"| valve block in REMOTE | {d['remote_pct']:.0f} % | - |")
print(f"| sheds | {len(d['sheds'])} | - |")
PY
echo "demo-dcs: outputs in $OUT (dcs/dcs_summary.json, dcs/dcs_trace.csv, gateway.log, sim/)"
