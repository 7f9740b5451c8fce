#!/usr/bin/env bash
# The paper's comparison on this machine: each checkpoint given (TULIP,
# LiDAR-SR, ILN; `NAME=PATH`) and the classical baselines, scored by
# `tulip eval` (official protocol) on real KITTI scans and on simulated ones,
# as one markdown table. A development measurement; no test runs it.
#   tools/compare_models.sh build/tulip ../shared/real/kitti OUT NAME=CK [NAME=CK ...]
set -euo pipefail
TULIP=$(realpath "${1:?tulip binary}")
REAL=$(realpath "${2:?folder of real KITTI .bin scans}")
OUT=${3:?output folder}
shift 3
[ $# -gt 0 ] || { echo "give at least one NAME=CHECKPOINT" >&2; exit 2; }
PY=/usr/bin/python3
mkdir -p "$OUT/real/val"
for s in "$REAL"/*.bin; do
  "$TULIP" convert "$s" "$OUT/real/val/$(basename "$s" .bin).npy" --profile kitti >/dev/null
done
[ -d "$OUT/sim" ] || "$TULIP" simulate --profile kitti --out "$OUT/sim" --train 0 --val 32 --seed 777 >/dev/null
for set in real sim; do
  "$TULIP" eval --data "$OUT/$set" --profile kitti --method bilinear bicubic nearest \
    --out "$OUT/eval_${set}_baselines" --quiet >/dev/null
  for spec in "$@"; do
    name=${spec%%=*}
    "$TULIP" eval --checkpoint "${spec#*=}" --data "$OUT/$set" --profile kitti --out "$OUT/eval_${set}_$name" \
      --quiet >/dev/null
  done
done
"$PY" - "$OUT" "$@" <<'PY'
import json, sys
out, specs = sys.argv[1], sys.argv[2:]
rows = [(n.split("=")[0], f"eval_{{}}_{n.split('=')[0]}", None) for n in specs]
rows += [(m, "eval_{}_baselines", m) for m in ("bilinear", "bicubic", "nearest")]
print("| method | real MAE (m) | real IoU | real CD (m²) | sim MAE (m) | sim IoU | sim CD (m²) |")
print("|---|---|---|---|---|---|---|")
for name, folder, method in rows:
    cells = []
    for s in ("real", "sim"):
        j = json.load(open(f"{out}/{folder.format(s)}/summary.json"))
        m = j["methods"][method] if method else next(v for k, v in j["methods"].items() if k in ("tulip", "lidarsr", "iln"))
        a = m["all"]
        cells += [f"{a['mae_m']['mean']:.4f}", f"{a['iou']['mean']:.4f}", f"{a['chamfer_sq_m2']['mean']:.4f}"]
    print(f"| {name} | " + " | ".join(cells) + " |")
PY
