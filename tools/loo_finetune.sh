#!/usr/bin/env bash
# Leave-one-out fine-tuning on a few real scans: for each scan, fine-tune a
# checkpoint on the others (`tulip train --init`) and evaluate on it, beside
# the checkpoint zero-shot and bilinear (official protocol). A development
# measurement on real data; no test runs it.
#   tools/loo_finetune.sh build/tulip models/kitti-sim.pth ../shared/real/kitti OUT [MINUTES] [LR]
set -euo pipefail
TULIP=$(realpath "${1:?tulip binary}")
INIT=$(realpath "${2:?checkpoint to start from}")
REAL=$(realpath "${3:?folder of real KITTI .bin scans}")
OUT=${4:?output folder}
MINUTES=${5:-2.5}
LR=${6:-5e-4}
mkdir -p "$OUT/images"
scans=("$REAL"/*.bin)
for s in "${scans[@]}"; do
  "$TULIP" convert "$s" "$OUT/images/$(basename "$s" .bin).npy" --profile kitti >/dev/null
done
for held in "${scans[@]}"; do
  k=$(basename "$held" .bin) fold="$OUT/fold_$k"
  rm -rf "$fold" && mkdir -p "$fold/train" "$fold/val"
  for s in "${scans[@]}"; do
    n=$(basename "$s" .bin)
    if [[ $n == "$k" ]]; then ln -s "$(realpath "$OUT/images/$n.npy")" "$fold/val/$n.npy"
    else ln -s "$(realpath "$OUT/images/$n.npy")" "$fold/train/$n.npy"; fi
  done
  "$TULIP" train --data "$fold" --profile kitti --init "$INIT" --out "$fold/run" --crop-width 256 --roll \
    --batch 1 --lr "$LR" --budget-minutes "$MINUTES" --warmup-minutes 0.1 --epochs 1000000 --eval-every 0 \
    --save-every 0 --workers 1 --threads 1 --quiet >"$fold/train.log" 2>&1
  "$TULIP" eval --data "$fold" --profile kitti --checkpoint "$fold/run/last.pth" --method tulip bilinear \
    --out "$fold/tuned" --quiet >/dev/null
  "$TULIP" eval --data "$fold" --profile kitti --checkpoint "$INIT" --method tulip --out "$fold/zero" --quiet >/dev/null
done
/usr/bin/python3 - "$OUT" <<'PY'
import json, sys, glob, os
rows = []
for fold in sorted(glob.glob(os.path.join(sys.argv[1], "fold_*"))):
    t = json.load(open(os.path.join(fold, "tuned", "summary.json")))["methods"]
    z = json.load(open(os.path.join(fold, "zero", "summary.json")))["methods"]
    get = lambda m, k: m["all"][k]["mean"]
    rows.append((os.path.basename(fold)[5:], [get(z["tulip"], k) for k in ("mae_m", "iou", "chamfer_sq_m2")],
                 [get(t["tulip"], k) for k in ("mae_m", "iou", "chamfer_sq_m2")],
                 [get(t["bilinear"], k) for k in ("mae_m", "iou", "chamfer_sq_m2")]))
print("| held-out frame | zero-shot MAE / IoU / CD | fine-tuned on the other 5 | bilinear |")
print("|---|---|---|---|")
fmt = lambda v: "%.3f / %.3f / %.3f" % tuple(v)
for name, z, t, b in rows:
    print("| %s | %s | %s | %s |" % (name, fmt(z), fmt(t), fmt(b)))
mean = lambda i: [sum(r[i][j] for r in rows) / len(rows) for j in range(3)]
print("| mean | %s | %s | %s |" % (fmt(mean(1)), fmt(mean(2)), fmt(mean(3))))
print("IoU better than bilinear: zero-shot %d/%d, fine-tuned %d/%d" % (
    sum(r[1][1] > r[3][1] for r in rows), len(rows), sum(r[2][1] > r[3][1] for r in rows), len(rows)))
PY
