"""`import tulip`: scan I/O, projections, the Upsampler and metrics from Python."""
import json
import os
import struct
import subprocess
import sys

import numpy as np
import pytest

import tulip

FIXTURES = os.environ.get("TULIP_FIXTURES", os.path.join(os.path.dirname(__file__), "..", "..", "tests", "fixtures"))
SCAN = os.path.join(FIXTURES, "projection", "kitti_scan.bin")
KITTI_MAX_RANGE = 80.0
REFERENCE_IMAGE = os.path.join(FIXTURES, "projection", "kitti_scan_range_intensity_64x1024x2.npy")


def test_read_scan_gives_the_files_records():
    points = tulip.read_scan(SCAN)
    raw = np.fromfile(SCAN, dtype=np.float32).reshape(-1, 4)
    assert points.dtype == np.float32
    assert points.shape == raw.shape
    np.testing.assert_array_equal(points, raw)


def test_write_scan_round_trips_every_format(tmp_path):
    points = tulip.read_scan(SCAN)
    for name, kwargs in [("a.pcd", {}), ("b.pcd", {"compress": True}), ("c.pcd", {"ascii": True}),
                         ("d.ply", {}), ("e.bin", {})]:
        path = str(tmp_path / name)
        tulip.write_scan(path, points, **kwargs)
        np.testing.assert_array_equal(tulip.read_scan(path), points, err_msg=name)


def test_rings_and_times_travel_as_columns(tmp_path):
    points = tulip.read_scan(SCAN)[:1000]
    ring = (np.arange(len(points)) % 64).astype(np.float32)[:, None]
    time = np.linspace(0, 0.1, len(points), dtype=np.float32)[:, None]
    full = np.hstack([points, ring, time])
    path = str(tmp_path / "r.bin")
    tulip.write_scan(path, full, fields="xyzirt")
    back = tulip.read_scan(path, fields="xyzirt")
    assert back.shape == (1000, 6)
    np.testing.assert_array_equal(back, full)


def test_project_matches_the_reference_projection():
    image = tulip.project(tulip.read_scan(SCAN), "kitti")
    assert image.shape == (64, 1024, 2)
    np.testing.assert_array_equal(image, np.load(REFERENCE_IMAGE))


def test_unproject_gives_a_point_per_pixel():
    image = tulip.project(tulip.read_scan(SCAN), "kitti")
    points = tulip.unproject(image, "kitti")
    assert points.shape == (64 * 1024, 4)
    ranges = np.linalg.norm(points[:, :3], axis=1)
    returned = image[..., 0].reshape(-1) > 0
    assert returned.sum() > 30000
    # Every pixel's point lies at its range (points come out in the reference's order).
    np.testing.assert_allclose(np.sort(ranges[ranges > 0]), np.sort(image[..., 0][image[..., 0] > 0]), rtol=1e-4)


def test_upsampler_uses_the_shipped_model_and_keeps_measured_rows():
    up = tulip.Upsampler()
    assert up.checkpoint.endswith("kitti-sim.pth")
    assert up.input_shape == (16, 1024) and up.output_shape == (64, 1024)
    full = tulip.project(tulip.read_scan(SCAN), "kitti")
    cloud, image = up.upsample(full, return_image=True)
    assert cloud.shape[1] == 4 and len(cloud) > 30000
    assert image.shape == (64, 1024, 2)
    np.testing.assert_array_equal(image[::4, :, 0], full[::4, :, 0])  # measured rows kept exactly
    # A scan gives the same as its projection.
    np.testing.assert_array_equal(up.upsample(tulip.read_scan(SCAN)), cloud)


def test_upsampler_with_mc_returns_sigma():
    up = tulip.Upsampler(mc=3, mc_batch=3)
    full = tulip.project(tulip.read_scan(SCAN), "kitti")
    cloud, sigma = up.upsample(full, return_sigma=True)
    assert sigma.shape == (64, 1024)
    assert np.all(sigma >= 0)


def test_ctrl_c_stops_a_long_upsample_between_network_calls():
    # A million MC passes would take hours; SIGINT half a second in must end
    # the call with KeyboardInterrupt (in a child, bounded by the timeout).
    script = f"""
import os, signal, threading
import tulip
signal.signal(signal.SIGINT, signal.default_int_handler)  # even where SIGINT was ignored
up = tulip.Upsampler(mc=1000000, mc_batch=8)
full = tulip.project(tulip.read_scan({SCAN!r}), "kitti")
threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT)).start()
try:
    up.upsample(full)
except KeyboardInterrupt:
    print("interrupted")
"""
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "interrupted"


def ipv4_checksum(header):
    total = sum(struct.unpack("!10H", header))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def write_capture(path, payloads):
    """UDP payloads to port 2368 as a pcap (Ethernet, IPv4), one a millisecond."""
    out = bytearray(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 1))
    for p, payload in enumerate(payloads):
        udp = struct.pack("!HHHH", 2368, 2368, 8 + len(payload), 0) + payload
        ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), p, 0, 64, 17, 0, bytes([192, 168, 1, 201]),
                         bytes([255, 255, 255, 255]))
        ip = ip[:10] + struct.pack("!H", ipv4_checksum(ip)) + ip[12:]
        frame = b"\xff" * 6 + b"\x60\x76\x88\x00\x00\x00" + b"\x08\x00" + ip + udp
        out += struct.pack("<IIII", p // 1000, (p % 1000) * 1000, len(frame), len(frame)) + frame
    path.write_bytes(bytes(out))


def write_vlp16_capture(path, turns):
    """A VLP-16 capture written from Velodyne's published packet layout: 12 firings a packet,
    0.4 degrees apart from azimuth 0, so each turn is a frame."""
    payloads = []
    for p in range(turns * 36000 // 40 // 12):
        payload = bytearray()
        for b in range(12):
            firing = p * 12 + b
            payload += struct.pack("<HH", 0xEEFF, (firing * 40) % 36000)
            for ch in range(32):
                raw = 0 if (firing + ch) % 13 == 0 else 2000 + (firing * 37 + ch * 101) % 8000  # 2 mm units
                payload += struct.pack("<HB", raw, (firing + ch * 3) % 256)
        payload += struct.pack("<IBB", p * 1327, 0x37, 0x22)  # time (us), strongest return, VLP-16
        payloads.append(bytes(payload))
    write_capture(path, payloads)


def pandar64_raw(rnd, ch):
    return 1000 + (rnd * 53 + ch * 97) % 30000  # 4 mm units


def write_pandar64_capture(path, turns):
    """A Hesai Pandar64 capture written from the Pandar64 manual's packet layout: 6 rounds of
    firing a packet, 1 degree apart from azimuth 0, so each turn is a frame."""
    payloads = []
    for p in range(turns * 360 // 6):
        payload = bytearray(struct.pack("<BBBBBBBB", 0xEE, 0xFF, 64, 6, 0, 4, 1, 0))
        for b in range(6):
            rnd = p * 6 + b
            payload += struct.pack("<H", (rnd * 100) % 36000)
            for ch in range(64):
                payload += struct.pack("<HB", pandar64_raw(rnd, ch), (rnd + ch) % 256)
        payload += bytes(8) + struct.pack("<HIBB", 600, (p * 6 + 5) * 56, 0x37, 0x42) + bytes([26, 12, 25, 0, 0, 0])
        payloads.append(bytes(payload))
    write_capture(path, payloads)


def test_capture_frames_match_the_command_line_and_upsample(tmp_path):
    cap_path = tmp_path / "v.pcap"
    write_vlp16_capture(cap_path, turns=3)
    capture = tulip.Capture(str(cap_path), sensor="vlp16")
    frames = list(capture)
    assert len(frames) == 3 and capture.stats["frames_complete"] == 3
    f = frames[1]
    assert f.points.shape[1] == 6 and len(f.points) > 10000
    assert set(np.unique(f.points[:, 4]).astype(int)) == set(range(16))  # rings
    assert f.image.shape[0] == 16 and f.image.shape[2] == 2
    # The same frame as `tulip convert --frame 1` writes it.
    cli = tmp_path / "f1.pcd"
    run = subprocess.run([os.environ["TULIP_BINARY"], "convert", str(cap_path), str(cli), "--sensor", "vlp16",
                          "--frame", "1"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    np.testing.assert_array_equal(tulip.read_scan(str(cli)), f.points)
    # A 16-beam frame upsamples with the shipped kitti model.
    assert len(tulip.Upsampler().upsample(f.points)) > len(f.points)
    with pytest.raises(ValueError, match="give either the Ouster metadata"):
        tulip.Capture(str(cap_path))
    with pytest.raises(tulip.DataError, match="cannot open"):
        tulip.Capture(str(tmp_path / "none.pcap"), sensor="vlp16")


def test_pandar64_capture_frames_follow_the_manual_and_match_the_command_line(tmp_path):
    cap_path = tmp_path / "p64.pcap"
    write_pandar64_capture(cap_path, turns=2)
    frames = list(tulip.Capture(str(cap_path), sensor="pandar64"))
    assert len(frames) == 2
    f = frames[1]
    assert len(f.points) == 360 * 64 and f.image.shape == (64, 1800, 2)
    assert set(np.unique(f.points[:, 4]).astype(int)) == set(range(64))
    # Its first point: round 360 (azimuth 0), channel 1 (the top beam, 14.882 deg up, -1.042 deg
    # azimuth offset); the manual's x right / y forward turned to x forward / y left.
    d, e, a = pandar64_raw(360, 0) * 0.004, np.radians(14.882), np.radians(-1.042)
    np.testing.assert_allclose(f.points[0, :3], [d * np.cos(e) * np.cos(a), -d * np.cos(e) * np.sin(a), d * np.sin(e)],
                               atol=1e-4)
    assert f.points[0, 4] == 63
    cli = tmp_path / "f1.pcd"
    run = subprocess.run([os.environ["TULIP_BINARY"], "convert", str(cap_path), str(cli), "--sensor", "pandar64",
                          "--frame", "1"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    np.testing.assert_array_equal(tulip.read_scan(str(cli)), f.points)


def test_metrics_match_the_command_line(tmp_path):
    gt = tulip.project(tulip.read_scan(SCAN), "kitti")
    pred = gt.copy()
    pred[1::4] = gt[0::4]  # a crude prediction: copy the row below
    m = tulip.metrics(gt, pred, "kitti")
    assert set(["all", "bins"]) <= set(m)
    assert m["all"]["mae_m"] > 0 and 0 < m["all"]["iou"] < 1
    np.save(tmp_path / "gt.npy", gt[..., 0] / KITTI_MAX_RANGE)  # the command takes normalized images
    np.save(tmp_path / "pred.npy", pred[..., 0] / KITTI_MAX_RANGE)
    out = tmp_path / "m.json"
    subprocess.run([os.environ["TULIP_BINARY"], "metrics", "--gt", str(tmp_path / "gt.npy"), "--pred",
                    str(tmp_path / "pred.npy"), "--profile", "kitti", "--json", str(out)], check=True,
                   capture_output=True)
    cli = json.load(open(out))["metrics"]
    assert m["all"]["iou"] == pytest.approx(cli["all"]["iou"], rel=1e-6)
    assert m["all"]["mae_m"] == pytest.approx(cli["all"]["mae_m"], rel=1e-5)


def test_errors_are_python_exceptions_with_the_message(tmp_path):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"x" * 33)
    with pytest.raises(ValueError, match="not a multiple of 16"):
        tulip.read_scan(str(bad))
    with pytest.raises(ValueError, match="no model ships for profile 'durlar'"):
        tulip.Upsampler(profile="durlar")
    with pytest.raises(ValueError, match="N x 3..6"):
        tulip.project(np.zeros((10, 9), np.float32), "kitti")
    assert issubclass(tulip.DataError, ValueError)


def test_help_is_useful():
    assert "shipped model" in tulip.Upsampler.__doc__
    assert "Releases the GIL" in tulip.Upsampler.upsample.__doc__


def test_rings_from_storage_order():
    points = tulip.read_scan(SCAN)
    ring, rings, ring_major = tulip.rings_from_order(points)
    assert ring.shape == (len(points),)
    assert np.all(np.diff(ring) >= 0)  # ring by ring
    assert ring[-1] == rings - 1


def test_upsampler_precision_fp32_and_bf16_agree_closely():
    full = tulip.project(tulip.read_scan(SCAN), "kitti")
    _, fp32 = tulip.Upsampler(precision="fp32").upsample(full, return_image=True)
    try:
        bf16_up = tulip.Upsampler(precision="bf16")
    except ValueError as e:  # only where this CPU has no bf16 path, saying why
        assert "AVX-512" in str(e)
        return
    _, bf16 = bf16_up.upsample(full, return_image=True)
    both = (fp32[..., 0] > 0) & (bf16[..., 0] > 0)
    assert both.sum() > 0.95 * (fp32[..., 0] > 0).sum()
    err = np.abs(fp32[..., 0] - bf16[..., 0])[both]
    assert 0 < err.mean() < 0.01 * fp32[..., 0][both].mean()
    with pytest.raises(ValueError, match="precision must be auto, fp32 or bf16"):
        tulip.Upsampler(precision="fp16")


def test_baseline_checkpoints_open_in_pytorch(tmp_path):
    # LiDAR-SR and ILN runs of `tulip train` are torch.save files PyTorch reads,
    # naming their kind and holding every parameter `tulip info` counts.
    import torch

    binary = os.environ["TULIP_BINARY"]
    data = str(tmp_path / "data")
    subprocess.run([binary, "simulate", "--out", data, "--train", "2", "--val", "1", "--quiet"], check=True)
    for model in ["lidarsr", "iln"]:
        run = str(tmp_path / model)
        subprocess.run([binary, "train", "--model", model, "--data", data, "--out", run, "--crop-width", "128",
                        "--batch", "1", "--max-steps", "1", "--eval-every", "0", "--quiet"], check=True,
                       capture_output=True)
        ck = torch.load(os.path.join(run, "last.pth"), map_location="cpu")
        assert ck["tulip_network"]["kind"] == model
        assert ck["tulip_network"]["config"]["img_size"] == [16, 128]
        info = subprocess.run([binary, "info", "--checkpoint", os.path.join(run, "last.pth")], check=True,
                              capture_output=True, text=True).stdout
        count = int(info.split("parameters: ")[1].split()[0].replace(",", ""))
        params = sum(v.numel() for k, v in ck["model"].items()
                     if v.is_floating_point() and "running_" not in k)
        assert params == count, model
        # The Upsampler takes them too; only ILN answers another output size.
        up = tulip.Upsampler(checkpoint=os.path.join(run, "last.pth"))
        assert up.model == model
        assert up.output_shape == (64, 1024)
        if model == "iln":
            assert tulip.Upsampler(checkpoint=os.path.join(run, "last.pth"), high=(64, 1024)).output_shape == (64, 1024)
        else:
            with pytest.raises(ValueError, match="only ILN"):
                tulip.Upsampler(checkpoint=os.path.join(run, "last.pth"), high=(128, 1024))


def test_tulip_checkpoints_run_the_same_in_plain_pytorch(tmp_path):
    # python/pytorch_tulip.py builds the network from its description with the
    # reference's names: tulip's checkpoints load into it whole and give
    # `tulip forward`'s output, the shipped model and a five-stage network
    # whose last stage is one token row high (its windows one row of 16).
    import sys
    import torch
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    import pytorch_tulip

    binary = os.environ["TULIP_BINARY"]
    data = str(tmp_path / "data")
    subprocess.run([binary, "simulate", "--out", data, "--train", "1", "--val", "1", "--quiet"], check=True)
    run = str(tmp_path / "five")
    subprocess.run([binary, "train", "--data", data, "--out", run, "--embed-dim", "8", "--depths", "2", "2", "2", "2",
                    "2", "--heads", "1", "1", "2", "2", "4", "--batch", "1", "--max-steps", "1", "--eval-every", "0",
                    "--quiet"], check=True, capture_output=True)
    shipped = os.path.join(os.path.dirname(__file__), "..", "..", "models", "kitti-sim.pth")
    for checkpoint in [shipped, os.path.join(run, "last.pth")]:
        net = pytorch_tulip.from_checkpoint(checkpoint)
        gen = torch.Generator().manual_seed(7)
        x = torch.rand(2, 1, *net.img_size, generator=gen) * 0.6
        with torch.no_grad():
            want = net(x).numpy()
        np.save(str(tmp_path / "x.npy"), x.numpy())
        subprocess.run([binary, "forward", "--checkpoint", checkpoint, "--input", str(tmp_path / "x.npy"), "--out",
                        str(tmp_path / "y.npy"), "--precision", "fp32"], check=True, capture_output=True)
        got = np.load(str(tmp_path / "y.npy"))
        assert got.shape == want.shape == (2, 1, 64, 1024), checkpoint
        np.testing.assert_allclose(got, want, atol=1e-4, err_msg=checkpoint)
