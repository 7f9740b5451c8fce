"""TULIP in plain PyTorch, written from the network's description (SPEC.md, section 2), with
the reference's state-dict names: it loads tulip's checkpoints as they are (the reference's
with their architecture given), so a model trained with tulip runs in PyTorch, and PyTorch's own speed on this network can
be measured beside tulip's (`python3 python/pytorch_tulip.py --help`).

    import torch, pytorch_tulip
    net = pytorch_tulip.from_checkpoint("models/kitti-sim.pth")   # eval mode
    y = net(x)   # x: B x 1 x H x W, log1p(range / max_range); y: B x 1 x Ht x Wt
"""
import argparse
import json
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


def _windows(x, mh, mw):
    """B x H x W x C -> (B * windows) x (mh * mw) x C, windows and their tokens row-major."""
    b, h, w, c = x.shape
    x = x.view(b, h // mh, mh, w // mw, mw, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(-1, mh * mw, c)


def _unwindows(x, mh, mw, b, h, w):
    c = x.shape[-1]
    x = x.view(b, h // mh, w // mw, mh, mw, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(b, h, w, c)


def _region_mask(h, w, mh, mw, sh, sw):
    """The shifted windows' mask: 0 within a region, -100 across regions."""
    regions = torch.zeros(1, h, w, 1)
    cuts_h = [slice(0, -mh), slice(-mh, -sh), slice(-sh, None)] if sh else [slice(None)]
    cuts_w = [slice(0, -mw), slice(-mw, -sw), slice(-sw, None)] if sw else [slice(None)]
    n = 0
    for a in cuts_h:
        for b in cuts_w:
            regions[:, a, b, :] = n
            n += 1
    ids = _windows(regions, mh, mw).squeeze(-1)
    mask = ids.unsqueeze(1) - ids.unsqueeze(2)
    return mask.masked_fill(mask != 0, -100.0).masked_fill(mask == 0, 0.0)


class DropPath(nn.Module):
    def __init__(self, p):
        super().__init__()
        self.p = p

    def forward(self, x):
        if not self.training or self.p == 0:
            return x
        keep = x.new_empty((x.shape[0],) + (1,) * (x.dim() - 1)).bernoulli_(1 - self.p)
        return x * keep / (1 - self.p)


class WindowAttention(nn.Module):
    def __init__(self, dim, heads, window, qkv_bias):
        super().__init__()
        mh, mw = window
        self.heads = heads
        self.scale = (dim // heads) ** -0.5
        self.relative_position_bias_table = nn.Parameter(torch.zeros((2 * mh - 1) * (2 * mw - 1), heads))
        rows, cols = torch.meshgrid(torch.arange(mh), torch.arange(mw), indexing="ij")
        pos = torch.stack([rows.flatten(), cols.flatten()])
        d = pos[:, :, None] - pos[:, None, :]
        self.register_buffer("relative_position_index", (d[0] + mh - 1) * (2 * mw - 1) + (d[1] + mw - 1))
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x, mask):
        bw, n, c = x.shape
        qkv = self.qkv(x).view(bw, n, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0] * self.scale, qkv[1], qkv[2]
        logits = q @ k.transpose(-2, -1)
        bias = self.relative_position_bias_table[self.relative_position_index.view(-1)]
        logits = logits + bias.view(n, n, -1).permute(2, 0, 1).unsqueeze(0)
        if mask is not None:
            windows = mask.shape[0]
            logits = logits.view(bw // windows, windows, self.heads, n, n) + mask.unsqueeze(1).unsqueeze(0)
            logits = logits.view(bw, self.heads, n, n)
        out = (logits.softmax(-1) @ v).transpose(1, 2).reshape(bw, n, c)
        return self.proj(out)


class Mlp(nn.Module):
    def __init__(self, dim, ratio):
        super().__init__()
        self.fc1 = nn.Linear(dim, int(dim * ratio))
        self.fc2 = nn.Linear(int(dim * ratio), dim)

    def forward(self, x):
        return self.fc2(F.gelu(self.fc1(x)))


class SwinBlock(nn.Module):
    def __init__(self, dim, heads, resolution, window, shifted, cfg, drop_path):
        super().__init__()
        h, w = resolution
        mh, mw = window
        if h < mh:  # a stage lower than the window: one row of mh * mw tokens
            mh, mw = 1, mh * mw
        self.window = (mh, mw)
        self.shift = (mh // 2, mw // 2) if shifted else (0, 0)
        eps = cfg["layer_norm_eps"]
        self.norm1 = nn.LayerNorm(dim, eps=eps)
        self.attn = WindowAttention(dim, heads, window, cfg["qkv_bias"])
        self.norm2 = nn.LayerNorm(dim, eps=eps)
        self.mlp = Mlp(dim, cfg["mlp_ratio"])
        self.drop_path = DropPath(drop_path)
        mask = _region_mask(h, w, mh, mw, *self.shift) if shifted else None
        self.register_buffer("attn_mask", mask, persistent=False)

    def forward(self, x):
        b, h, w, c = x.shape
        mh, mw = self.window
        sh, sw = self.shift
        y = self.norm1(x)
        if sh or sw:
            y = torch.roll(y, (-sh, -sw), (1, 2))
        y = _unwindows(self.attn(_windows(y, mh, mw), self.attn_mask), mh, mw, b, h, w)
        if sh or sw:
            y = torch.roll(y, (sh, sw), (1, 2))
        x = x + self.drop_path(y)
        return x + self.drop_path(self.mlp(self.norm2(x)))


class PatchMerging(nn.Module):
    def __init__(self, dim, eps):
        super().__init__()
        self.norm = nn.LayerNorm(4 * dim, eps=eps)
        self.reduction = nn.Linear(4 * dim, 2 * dim, bias=False)

    def forward(self, x):
        x = torch.cat([x[:, 0::2, 0::2], x[:, 1::2, 0::2], x[:, 0::2, 1::2], x[:, 1::2, 1::2]], -1)
        return self.reduction(self.norm(x))


class PatchUnmerging(nn.Module):
    """Conv1x1 to twice the channels, then PixelShuffle(2): half the channels at twice the size."""

    def __init__(self, dim):
        super().__init__()
        self.expand = nn.Conv2d(dim, 2 * dim, 1)

    def forward(self, x):
        return F.pixel_shuffle(self.expand(x.permute(0, 3, 1, 2)), 2).permute(0, 2, 3, 1)


class Stage(nn.Module):
    def __init__(self, dim, depth, heads, resolution, cfg, drop_paths, downsample=None, upsample=None):
        super().__init__()
        self.blocks = nn.ModuleList(
            SwinBlock(dim, heads, resolution, cfg["window_size"], k % 2 == 1, cfg, drop_paths[k]) for k in range(depth))
        if downsample:
            self.downsample = PatchMerging(dim, cfg["layer_norm_eps"])
        if upsample:
            self.upsample = PatchUnmerging(dim)

    def forward(self, x):
        for blk in self.blocks:
            x = blk(x)
        if hasattr(self, "downsample"):
            x = self.downsample(x)
        if hasattr(self, "upsample"):
            x = self.upsample(x)
        return x


class Tulip(nn.Module):
    """The reference runs' variant: circular padding, patch unmerging, pixel-shuffle head."""

    # What a config may leave out: the reference's defaults.
    DEFAULTS = {"in_chans": 1, "mlp_ratio": 4.0, "qkv_bias": True, "layer_norm_eps": 1e-6, "drop_path_rate": 0.1,
                "patch_size": [1, 4], "window_size": [2, 8]}

    def __init__(self, cfg):
        super().__init__()
        cfg = {**self.DEFAULTS, **cfg}
        for key, want in [("circular_padding", True), ("patch_unmerging", True), ("pixel_shuffle", True),
                          ("swin_v2", False)]:
            if cfg.get(key, want) != want:
                raise ValueError(f"pytorch_tulip builds {key}={want} only, the config has {cfg[key]}")
        c, depths, heads = cfg["embed_dim"], cfg["depths"], cfg["num_heads"]
        (h, w), (ph, pw) = cfg["img_size"], cfg["patch_size"]
        th, tw = cfg["target_img_size"]
        eps = cfg["layer_norm_eps"]
        self.img_size = (h, w)
        self.pad = pw // 2
        self.patch_embed = nn.Module()
        self.patch_embed.proj = nn.Conv2d(cfg["in_chans"], c, (ph, 2 * pw), (ph, pw))
        self.patch_embed.norm = nn.LayerNorm(c, eps=eps)
        rates = torch.linspace(0, cfg["drop_path_rate"], sum(depths)).tolist()
        slices = [rates[sum(depths[:i]):sum(depths[:i + 1])] for i in range(len(depths))]
        grid = (h // ph, w // pw)
        levels = len(depths)
        res = [(grid[0] // 2 ** i, grid[1] // 2 ** i) for i in range(levels)]
        self.layers = nn.ModuleList(
            Stage(c * 2 ** i, depths[i], heads[i], res[i], cfg, slices[i], downsample=i < levels - 1)
            for i in range(levels))
        self.first_patch_expanding = PatchUnmerging(c * 2 ** (levels - 1))
        self.layers_up = nn.ModuleList()
        self.skip_connection_layers = nn.ModuleList()
        for j in range(levels - 1):
            k = levels - 2 - j
            d = c * 2 ** k
            self.skip_connection_layers.append(nn.Linear(2 * d, d))
            self.layers_up.append(Stage(d, depths[k], heads[k], res[k], cfg, slices[k], upsample=j < levels - 2))
        self.norm_up = nn.LayerNorm(c, eps=eps)
        r = int(math.isqrt(th * tw // (h * w))) * 2 * int(math.isqrt(ph * pw // 4))
        self.ps_head = nn.Module()
        self.ps_head.conv_expand = nn.Sequential(nn.Conv2d(c, c * r * r, 1), nn.LeakyReLU(0.01), nn.PixelShuffle(r))
        self.decoder_pred = nn.Conv2d(c, 1, 1, bias=False)

    def forward(self, x):
        x = F.pad(x, (self.pad, self.pad, 0, 0), mode="circular")
        x = self.patch_embed.norm(self.patch_embed.proj(x).permute(0, 2, 3, 1))
        skips = []
        for stage in self.layers:
            skips.append(x)
            x = stage(x)
        x = self.first_patch_expanding(x)
        for j, stage in enumerate(self.layers_up):
            x = self.skip_connection_layers[j](torch.cat([x, skips[len(self.layers) - 2 - j]], -1))
            x = stage(x)
        x = self.norm_up(x).permute(0, 3, 1, 2)
        return self.decoder_pred(self.ps_head.conv_expand(x))


def config_of(checkpoint):
    """The architecture a checkpoint of tulip holds."""
    if "tulip_config" in checkpoint:
        return dict(checkpoint["tulip_config"])
    if "tulip_network" in checkpoint:
        kind = checkpoint["tulip_network"].get("kind", "tulip")
        if kind != "tulip":
            raise ValueError(f"this checkpoint holds a {kind} network, not TULIP")
        return dict(checkpoint["tulip_network"]["config"])
    raise ValueError("no network config in this checkpoint: pass one to from_checkpoint(path, config)")


def from_checkpoint(path, config=None):
    ck = torch.load(path, map_location="cpu")
    net = Tulip(config or config_of(ck))
    net.load_state_dict(ck["model"] if "model" in ck else ck, strict=True)
    return net.eval()


def _time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def main():
    ap = argparse.ArgumentParser(description="Time TULIP in plain PyTorch: one forward pass (batch 1), the MC "
                                             "passes of a frame (batches of 8), one training step (forward, L1 "
                                             "loss, backward, AdamW).")
    ap.add_argument("--checkpoint", help="a tulip or reference checkpoint (default: an untrained --preset)")
    ap.add_argument("--preset", default="tulip_base", choices=["tulip_base", "tulip_large"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=8, help="training batch")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--mc", type=int, default=50, help="MC-dropout passes to time (0: none)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.checkpoint:
        net = from_checkpoint(args.checkpoint)
    else:
        presets = {"tulip_base": ([2, 2, 2, 2], [3, 6, 12, 24], [16, 1024], [64, 1024]),
                   "tulip_large": ([2, 2, 2, 2, 2], [3, 6, 12, 24, 48], [32, 2048], [128, 2048])}
        depths, heads, size, target = presets[args.preset]
        net = Tulip({"embed_dim": 96, "depths": depths, "num_heads": heads, "img_size": size,
                     "target_img_size": target}).eval()
    x1 = torch.rand(1, 1, *net.img_size)
    with torch.no_grad():
        net(x1)
        forward = _time(lambda: net(x1), args.repeat)
        # The MC passes of one frame in batches of 8, as the reference runs them
        # (its presets' dropout rates are 0: the passes are plain forwards).
        x8 = x1.expand(8, -1, -1, -1).contiguous()
        mc = _time(lambda: [net(x8[:min(8, args.mc - k)]) for k in range(0, args.mc, 8)], 1) if args.mc else None
    net.train()
    xb = torch.rand(args.batch, 1, *net.img_size)
    target = torch.rand(net(xb).shape)
    opt = torch.optim.AdamW(net.parameters(), lr=5e-4, betas=(0.9, 0.95), weight_decay=0.01)

    def step():
        opt.zero_grad(set_to_none=True)
        (net(xb) - target).abs().mean().backward()
        opt.step()

    step()
    train = _time(step, args.repeat)
    print(json.dumps({"torch": torch.__version__, "threads": args.threads, "forward_s": forward, "mc": args.mc,
                      "mc_s": mc,
                      "train_step_s": train, "batch": args.batch,
                      "parameters": sum(p.numel() for p in net.parameters())}))


if __name__ == "__main__":
    main()
