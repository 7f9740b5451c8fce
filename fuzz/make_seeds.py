#!/usr/bin/env python3
"""Writes the small seed inputs of fuzz/seeds/ (run from anywhere; standard
library only). The pickle and archive seeds have the layout of torch.save
without needing torch: stand-ins named like torch's classes."""
import collections, io, os, pickle, struct, sys, types, zipfile

here = os.path.dirname(os.path.abspath(__file__))


def put(harness, name, data):
    d = os.path.join(here, "seeds", harness)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


pts = [(1.0, 2.0, 0.5, 0.25), (-3.0, 4.0, -1.5, 0.75), (10.0, -2.0, 0.0, 1.0)]
put("fuzz_scan_bin", "three.bin", b"".join(struct.pack("<4f", *p) for p in pts))
put("fuzz_scan_nuscenes", "three.pcd.bin", b"".join(struct.pack("<5f", *p, r) for r, p in enumerate(pts)))

head = "VERSION 0.7\nFIELDS x y z intensity ring\nSIZE 4 4 4 4 2\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n" \
       "WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n"
put("fuzz_scan_pcd", "ascii.pcd", head + "DATA ascii\n" + "".join("%g %g %g %g %d\n" % (*p, r) for r, p in enumerate(pts)))
put("fuzz_scan_pcd", "binary.pcd", (head + "DATA binary\n").encode() +
    b"".join(struct.pack("<4fH", *p, r) for r, p in enumerate(pts)))
# binary_compressed: field-major data as one LZF literal run.
raw = b"".join(struct.pack("<%df" % 3, *[p[k] for p in pts]) for k in range(4)) + struct.pack("<3H", 0, 1, 2)
lzf = bytes([len(raw) - 1]) + raw if len(raw) <= 32 else b"".join(
    bytes([len(raw[i:i + 32]) - 1]) + raw[i:i + 32] for i in range(0, len(raw), 32))
put("fuzz_scan_pcd", "compressed.pcd", (head + "DATA binary_compressed\n").encode() +
    struct.pack("<II", len(lzf), len(raw)) + lzf)

ply = "ply\nformat %s 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n" \
      "property float intensity\nend_header\n"
put("fuzz_scan_ply", "ascii.ply", ply % "ascii" + "".join("%g %g %g %g\n" % p for p in pts))
put("fuzz_scan_ply", "binary.ply", (ply % "binary_little_endian").encode() + b"".join(struct.pack("<4f", *p) for p in pts))
put("fuzz_scan_ply", "big.ply", (ply % "binary_big_endian").encode() + b"".join(struct.pack(">4f", *p) for p in pts))


def npy(descr, shape, payload, fortran=False):
    h = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, fortran, shape)
    h += " " * (63 - (10 + len(h)) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h.encode() + payload


put("fuzz_npy", "hw.npy", npy("<f4", "(2, 3)", struct.pack("<6f", *range(6))))
put("fuzz_npy", "hw2.npy", npy("<f4", "(2, 2, 2)", struct.pack("<8f", *range(8))))
put("fuzz_npy", "f8_fortran.npy", npy("<f8", "(2, 3)", struct.pack("<6d", *range(6)), True))
put("fuzz_npy", "u2.npy", npy("<u2", "(4,)", struct.pack("<4H", 1, 2, 3, 4)))
put("fuzz_rimg", "two.rimg", struct.pack("<QQ", 2, 2) + struct.pack("<4e", 1.0, 2.0, 0.0, 80.0))

put("fuzz_config", "run.json", "\x00" + '{"preset": "tulip_base", "epochs": 3, "lr": 0.0005, "low": [16, 1024]}')
put("fuzz_config", "run.yaml", "\x01" + "preset: tulip_base\nepochs: 3\nlr: 5.0e-4\nlow: [16, 1024]\nname: 'x'\n")
put("fuzz_profile", "uniform.json", '{"name": "mine", "rows": 16, "cols": 512, "max_range": 100, "min_range": 0.5, '
    '"fov_up": 15, "fov_down": -15}')
put("fuzz_profile", "table.json", '{"name": "t", "rows": 4, "cols": 8, "max_range": 50, '
    '"elevation_table": [-10, -3, 0, 5]}')
# Velodyne tables: the first byte picks the model (0 vlp16, 1 vlp32c, 2 hdl32, 3 hdl64).
for model, lasers in ((0, 16), (1, 32), (2, 32), (3, 64)):
    elev = ", ".join("%g" % (-25 + i * 40.0 / lasers) for i in range(lasers))
    az = ", ".join("%g" % ((i % 4 - 1.5) * 1.2) for i in range(lasers))
    dist = ", ".join("%g" % (1.2 + 0.01 * i) for i in range(lasers))
    put("fuzz_velodyne_calibration", "model%d.json" % model, chr(model) + '{"elevation_deg": [%s], '
        '"azimuth_offset_deg": [%s], "distance_offset_m": [%s], "distance_unit_m": 0.002}' % (elev, az, dist))

# A Hesai angle-correction file: a header line, then channel,elevation,azimuth.
put("fuzz_hesai_calibration", "angles.csv", "Channel,Elevation,Azimuth\r\n" + "".join(
    "%d,%.3f,%.3f\r\n" % (ch, 15 - ch * 0.62, (ch % 6 - 2.5) * 2.083) for ch in range(1, 65)))

# A state dict {"w": tensor[2]} as torch.save writes it.
torch = types.ModuleType("torch")
utils = types.ModuleType("torch._utils")
sys.modules.update({"torch": torch, "torch._utils": utils})


class FloatStorage:
    pass


FloatStorage.__module__ = "torch"
torch.FloatStorage = FloatStorage


def _rebuild_tensor_v2(*args):
    pass


_rebuild_tensor_v2.__module__ = "torch._utils"
utils._rebuild_tensor_v2 = _rebuild_tensor_v2


class Storage:
    pass


class Tensor:
    def __reduce__(self):
        return (_rebuild_tensor_v2, (Storage(), 0, (2,), (1,), False, collections.OrderedDict()))


class Pickler(pickle.Pickler):
    def persistent_id(self, obj):
        return ("storage", FloatStorage, "0", "cpu", 2) if isinstance(obj, Storage) else None


buf = io.BytesIO()
Pickler(buf, protocol=2).dump({"model": collections.OrderedDict([("w", Tensor())]), "epoch": 3})
pkl = buf.getvalue()
put("fuzz_pickle", "state_dict.pkl", pkl)
zbuf = io.BytesIO()
with zipfile.ZipFile(zbuf, "w", zipfile.ZIP_STORED) as z:
    # Fixed record times: the same bytes on every run.
    for name, data in (("archive/data.pkl", pkl), ("archive/byteorder", "little"),
                       ("archive/data/0", struct.pack("<2f", 1.5, -2.0)), ("archive/version", "3\n")):
        z.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data)
put("fuzz_archive", "state_dict.pth", zbuf.getvalue())
