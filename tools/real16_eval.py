#!/usr/bin/env python3
"""The main use case on real data: a real 16-beam scan in, a 64-beam cloud out.

Keeps every 4th ring of real 64-beam KITTI scans (rings = the azimuth
wrap-arounds in storage order, as tulip finds them) to get real 16-beam scans,
upsamples them with a model (tulip.Upsampler: the scan's 16 rings go on the
low-res rows), and scores the prediction against the full scan's projection
(official protocol), beside linear interpolation between the same input rows.
A development measurement on real data; no test runs it.

  PYTHONPATH=build/python tools/real16_eval.py ../shared/real/kitti/*.bin [--checkpoint CK]
"""
import argparse

import numpy as np

import tulip


def linear_rows(image, factor):
    """Linear interpolation between rows 0, f, 2f, ... (the last kept row repeated above)."""
    rows = image.shape[0]
    out = np.zeros_like(image)
    kept = list(range(0, rows, factor))
    for r in range(rows):
        lo = (r // factor) * factor
        hi = lo + factor
        if hi >= rows:
            out[r] = image[lo]
        else:
            w = (r - lo) / factor
            out[r] = (1 - w) * image[lo] + w * image[hi]
    out[kept] = image[kept]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scans", nargs="+")
    ap.add_argument("--checkpoint", default=None)
    a = ap.parse_args()
    up = tulip.Upsampler(checkpoint=a.checkpoint, profile="kitti")
    print("model:", up.checkpoint)
    rows = []
    for path in a.scans:
        full = tulip.read_scan(path)
        ring, rings, ring_major = tulip.rings_from_order(full)
        assert ring_major, path
        scan16 = full[ring % 4 == 0]
        truth = tulip.project(full, "kitti")
        _, pred = up.upsample(scan16, return_image=True)
        lin = linear_rows(pred, 4)  # pred's rows 0, 4, ... are the input as placed
        m = tulip.metrics(truth, pred, "kitti")["all"]
        b = tulip.metrics(truth, lin, "kitti")["all"]
        rows.append((path.split("/")[-1], rings, len(scan16), m, b))
        print("%s: %d rings -> %d points kept; tulip MAE %.3f IoU %.3f CD %.3f | linear MAE %.3f IoU %.3f CD %.3f" % (
            rows[-1][0], rings, len(scan16), m["mae_m"], m["iou"], m["chamfer_sq_m2"], b["mae_m"], b["iou"],
            b["chamfer_sq_m2"]))
    mean = lambda k, i: np.mean([r[i][k] for r in rows])
    print("mean: tulip MAE %.3f IoU %.3f CD %.3f | linear MAE %.3f IoU %.3f CD %.3f; tulip IoU better on %d/%d" % (
        mean("mae_m", 3), mean("iou", 3), mean("chamfer_sq_m2", 3), mean("mae_m", 4), mean("iou", 4),
        mean("chamfer_sq_m2", 4), sum(r[3]["iou"] > r[4]["iou"] for r in rows), len(rows)))


if __name__ == "__main__":
    main()
