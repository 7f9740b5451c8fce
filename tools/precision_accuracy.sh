#!/usr/bin/env bash
# bf16 against fp32 inference with one model: the official metrics of both
# (tulip eval --precision) and the largest range difference of the predicted
# images (tulip upsample --range-image), on real KITTI scans and on simulated
# ones. A development measurement; no test runs it.
#   tools/precision_accuracy.sh build/tulip ../shared/real/kitti OUT [CHECKPOINT [KIND]]
# KIND: the checkpoint's model, tulip (default), lidarsr or iln.
set -euo pipefail
TULIP=$(realpath "${1:?tulip binary}")
REAL=$(realpath "${2:?folder of real KITTI .bin scans}")
OUT=${3:?output folder}
CK=${4:-kitti-sim}
KIND=${5:-tulip}
PY=/usr/bin/python3  # Debian's python3 has numpy
mkdir -p "$OUT/real/val" "$OUT/up"
for s in "$REAL"/*.bin; do
  "$TULIP" convert "$s" "$OUT/real/val/$(basename "$s" .bin).npy" --profile kitti >/dev/null
done
[ -d "$OUT/sim" ] || "$TULIP" simulate --profile kitti --out "$OUT/sim" --train 0 --val 32 --seed 777 >/dev/null
for set in real sim; do
  for p in fp32 bf16; do
    "$TULIP" eval --checkpoint "$CK" --data "$OUT/$set" --profile kitti --method "$KIND" --precision $p \
      --out "$OUT/eval_${set}_$p" --quiet >/dev/null
    "$TULIP" upsample --checkpoint "$CK" --input "$OUT/$set/val" --out "$OUT/up/${set}_$p" --precision $p \
      --range-image --format bin --quiet >/dev/null
  done
done
"$PY" - "$OUT" "$KIND" <<'PY'
import json, sys, glob, os
import numpy as np
out, kind = sys.argv[1], sys.argv[2]
print("| frames | MAE fp32 -> bf16 | IoU fp32 -> bf16 | CD fp32 -> bf16 | largest range difference (pixels returned in both) | pixels returned in only one |")
print("|---|---|---|---|---|---|")
for s in ("real", "sim"):
    m = {p: json.load(open(f"{out}/eval_{s}_{p}/summary.json")) for p in ("fp32", "bf16")}
    def get(p, k):
        return m[p]["methods"][kind]["all"][k]["mean"]
    worst, flipped, pixels = 0.0, 0, 0
    for f in sorted(glob.glob(f"{out}/up/{s}_fp32/*_range.npy")):
        a = np.load(f)[..., 0]
        b = np.load(f.replace(f"{s}_fp32", f"{s}_bf16"))[..., 0]
        both = (a > 0) & (b > 0)
        worst = max(worst, float(np.abs(a - b)[both].max()))
        flipped += int(((a > 0) != (b > 0)).sum())
        pixels += a.size
    mae = [get(p, "mae_m") for p in ("fp32", "bf16")]
    iou = [get(p, "iou") for p in ("fp32", "bf16")]
    cd = [get(p, "chamfer_sq_m2") for p in ("fp32", "bf16")]
    n = len(glob.glob(f"{out}/{s}/val/*.npy"))
    print(f"| {n} {s} | {mae[0]:.4f} -> {mae[1]:.4f} ({100*(mae[1]/mae[0]-1):+.2f}%) "
          f"| {iou[0]:.4f} -> {iou[1]:.4f} ({iou[1]-iou[0]:+.4f}) "
          f"| {cd[0]:.4f} -> {cd[1]:.4f} ({100*(cd[1]/cd[0]-1):+.2f}%) | {worst:.3f} m "
          f"| {flipped} of {pixels} ({100*flipped/pixels:.3f}%) |")
PY
