#!/usr/bin/env python3
"""Trains deixis's upper-body refiner (deixis_vision::refine) and exports it
to ONNX.

The refiner reads a 128 x 128 crop centred on BlazePose's neck, three of its
torso lengths on a side, and regresses where the rig's BODY_25 joints 1-8
(neck, shoulders, elbows, wrists, mid-hip) lie in it: 16 numbers, offsets
from the crop's centre in units of its side. The data come from rendered
people (`cargo run --release -p deixis-pipeline --example refiner_data --
PEOPLE SEED OUT`); train on some seeds, validate on another.

    python3 -m venv /tmp/t && /tmp/t/bin/pip install -r tools/requirements-train.txt
    /tmp/t/bin/python tools/train_refiner.py --train d1 d2 --val d9 --epochs 30 --out refiner.onnx

Augmentation: left-right mirroring (the joints swapped), a small random
scale and shift of the crop, per-channel colour gains, brightness and
noise. --hold-outfit K leaves outfit K out of the training set (to measure
how it does on clothes it has not seen). Seeded (--seed) and
deterministic on the CPU.
"""
import argparse
import io
import json
import math
import os
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

SIDE = 128
JOINTS = [1, 2, 3, 4, 5, 6, 7, 8]
# Mirroring swaps the right and left arm (output order above).
MIRROR = [0, 4, 5, 6, 1, 2, 3, 7]
NAMES = ["neck", "r-shoulder", "r-elbow", "r-wrist", "l-shoulder", "l-elbow", "l-wrist", "mid-hip"]


# The largest data file read, bytes (3000 people give about 130 MB).
MAX_DATA_BYTES = 8 << 30


def load(prefix, hold_outfit=None, only_outfit=None):
    # A file still being written (or cut short) is read up to its last
    # whole crop and whole row, whichever comes first. Each is sized before
    # it is read.
    for ext in (".csv", ".bin"):
        st = os.stat(prefix + ext)
        if not os.path.isfile(prefix + ext) or st.st_size > MAX_DATA_BYTES:
            raise SystemExit(f"{prefix}{ext}: not a regular file of at most {MAX_DATA_BYTES} bytes")
    text = open(prefix + ".csv").read()
    text = text[: text.rfind("\n") + 1]
    rows = np.genfromtxt(io.StringIO(text), delimiter=",", names=True)
    rows = np.atleast_1d(rows)
    raw = np.fromfile(prefix + ".bin", dtype=np.uint8)
    n = min(len(rows), len(raw) // (SIDE * SIDE * 3))
    raw = raw[: n * SIDE * SIDE * 3].reshape(-1, SIDE, SIDE, 3)
    rows = rows[:n]
    keep = np.ones(len(rows), bool)
    if hold_outfit is not None:
        keep &= rows["outfit"] != hold_outfit
    if only_outfit is not None:
        keep &= rows["outfit"] == only_outfit
    rows, raw = rows[keep], raw[keep]
    rig = np.stack([np.stack([rows[f"rx{j}"], rows[f"ry{j}"]], 1) for j in JOINTS], 1).astype(np.float32)
    blaze = np.stack([np.stack([rows[f"bx{j}"], rows[f"by{j}"], rows[f"bc{j}"]], 1) for j in JOINTS], 1).astype(np.float32)
    return raw, rig, blaze, rows["kind"].astype(int), rows["right"].astype(int)


# The refiner's convolutions: (in, out, stride) after the input's channels.
REFINER_LAYERS = [(16, 2), (32, 2), (32, 1), (64, 2), (64, 1), (96, 2), (96, 1), (128, 2)]


class Net(nn.Module):
    """3 x 3 convolutions (batch norm, ReLU) down to 4 x 4, then two dense
    layers; `layers` is [(out channels, stride)], `outputs` the numbers
    answered. The last layer starts at zero, so the net begins where
    BlazePose is."""

    def __init__(self, channels=3, layers=REFINER_LAYERS, outputs=16):
        super().__init__()

        def block(i, o, s):
            return [nn.Conv2d(i, o, 3, s, 1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True)]

        seq, i = [], channels
        for o, s in layers:
            seq += block(i, o, s)
            i = o
        self.features = nn.Sequential(*seq)
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(i * 4 * 4, 256), nn.ReLU(inplace=True), nn.Linear(256, outputs))
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, x):
        return self.head(self.features(x))


def check_replaceable(path):
    """Refuses, before any work, an output that exists and is not a regular
    file (a FIFO, a device, a folder)."""
    if os.path.lexists(path) and not os.path.isfile(path):
        raise SystemExit(f"{path}: exists and is not a regular file; not replaced")


def write_replacing(path, write):
    """write(tmp) into a file beside `path`, then renamed over it: an
    interrupted or failed run leaves `path` as it was."""
    check_replaceable(path)
    tmp = path + ".tmp"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp) and os.path.isfile(tmp):
            os.remove(tmp)


def export(net, example, path, input_name, output_name, cfg):
    """The net as ONNX at `path` and `cfg` as JSON beside it (same name,
    .json), each written whole or not at all."""
    net.eval()
    write_replacing(path, lambda t: torch.onnx.export(net, example, t, input_names=[input_name],
                                                      output_names=[output_name], opset_version=13, dynamo=False))

    def dump(t):
        with open(t, "w") as f:
            json.dump(cfg, f, indent=1)
    write_replacing(json_path(path), dump)


def json_path(out):
    return out.rsplit(".", 1)[0] + ".json"


# The heat maps' spread, crop pixels (deixis_vision::refine::HEAT_SIGMA_PX).
HEAT_SIGMA = 2.0


def heatmaps(base, conf, side=SIDE, sigma=HEAT_SIGMA):
    """base: N x J x 2 (crop units), conf: N x J (0 where missing) ->
    N x J x side x side: per joint a Gaussian of `sigma` pixels at
    BlazePose's joint times its confidence (as deixis_vision::refine draws
    them)."""
    c = torch.arange(side, dtype=torch.float32) + 0.5
    px = (base[..., 0] + 0.5) * side
    py = (base[..., 1] + 0.5) * side
    gx = torch.exp(-((c[None, None, :] - px[..., None]) ** 2) / (2 * sigma ** 2))
    gy = torch.exp(-((c[None, None, :] - py[..., None]) ** 2) / (2 * sigma ** 2))
    return gy[..., :, None] * gx[..., None, :] * conf[..., None, None]


def bases(blaze):
    """The point each output is an offset from (BlazePose's joint, or the
    crop's centre where it is missing) and the joints' confidences (0 where
    missing)."""
    present = ~np.isnan(blaze[..., 0])
    base = np.where(present[..., None], np.nan_to_num(blaze[..., :2]), 0.0).astype(np.float32)
    conf = np.where(present, blaze[..., 2], 0.0).astype(np.float32)
    return torch.from_numpy(base), torch.from_numpy(conf)


def augment(x, y, base, conf, g):
    """x: N x 3 x S x S in 0..1, y and base: N x 8 x 2 (crop units), conf:
    N x 8. Returns copies, mirrored, scaled and shifted alike."""
    n = x.shape[0]
    flip = torch.rand(n, generator=g) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(3), x)

    def mirror(v):
        vm = v[:, MIRROR].clone()
        if vm.dim() == 3:
            vm[..., 0] = -vm[..., 0]
        return torch.where(flip[:, None, None] if v.dim() == 3 else flip[:, None], vm, v)

    y, base, conf = mirror(y), mirror(base), mirror(conf)
    # Scale s and shift (tx, ty) of the crop: the sampled crop is the
    # original's centre + t, side s (crop units); a point p becomes (p - t) / s.
    s = torch.exp((torch.rand(n, generator=g) - 0.5) * 2 * math.log(1.08))
    t = (torch.rand(n, 2, generator=g) - 0.5) * 0.08
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0] = s
    theta[:, 1, 1] = s
    theta[:, :, 2] = 2 * t
    grid = F.affine_grid(theta, x.shape, align_corners=False)
    x = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    y = (y - t[:, None, :]) / s[:, None, None]
    # A missing joint's base stays the centre: it has no heat map to move.
    moved = (base - t[:, None, :]) / s[:, None, None]
    base = torch.where((conf > 0)[..., None], moved, base)
    gain = 1 + (torch.rand(n, 3, 1, 1, generator=g) - 0.5) * 0.5
    bright = (torch.rand(n, 1, 1, 1, generator=g) - 0.5) * 0.3
    x = x * gain * (0.6 + 0.8 * torch.rand(n, 1, 1, 1, generator=g)) + bright
    x = x + torch.randn(x.shape, generator=g) * 0.03 * torch.rand(n, 1, 1, 1, generator=g)
    return x.clamp(0, 1), y, base, conf


def to_tensor(raw):
    return torch.from_numpy(raw).permute(0, 3, 1, 2).float() / 255.0


def net_input(x, base, conf, heat):
    return torch.cat([x, heatmaps(base, conf)], 1) if heat else x


def report(name, pred, rig, blaze, kind, right):
    """Median error per joint in torso lengths (a torso is 1/3 of the crop)."""
    e_net = np.linalg.norm(pred - rig, axis=2) * 3
    e_bp = np.linalg.norm(blaze[..., :2] - rig, axis=2) * 3
    out = {"crops": int(len(rig))}
    print(f"{name}: {len(rig)} crops; median error in torso lengths, BlazePose -> refiner")
    for j, nm in enumerate(NAMES):
        ok = ~np.isnan(e_bp[:, j])
        print(f"  {nm:11s} {np.median(e_bp[ok, j]):.4f} -> {np.median(e_net[ok, j]):.4f}")
        out[nm] = [float(np.median(e_bp[ok, j])), float(np.median(e_net[ok, j]))]
    # The pointing arm (kind 0): shoulder and wrist of the arm raised.
    pk = kind == 0
    s_idx = np.where(right[pk] == 1, 1, 4)
    w_idx = np.where(right[pk] == 1, 3, 6)
    r = np.arange(pk.sum())
    for nm, idx in [("pointing shoulder", s_idx), ("pointing wrist", w_idx)]:
        eb, en = e_bp[pk][r, idx], e_net[pk][r, idx]
        ok = ~np.isnan(eb)
        print(f"  {nm:18s} {np.median(eb[ok]):.4f} -> {np.median(en[ok]):.4f} (90th {np.percentile(eb[ok], 90):.4f} -> {np.percentile(en[ok], 90):.4f})")
        out[nm] = [float(np.median(eb[ok])), float(np.median(en[ok]))]
    return out


class Export(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        return self.net(x)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", nargs="+", required=True)
    ap.add_argument("--val", required=True)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--hold-outfit", type=int, default=None)
    ap.add_argument("--heatmaps", action="store_true",
                    help="also give the net BlazePose's joints as heat maps and have it answer offsets from them")
    ap.add_argument("--joint-weights", default="1,1,1,1,1,1,1,1",
                    help="the loss's weight per output joint (neck, r-shoulder, r-elbow, r-wrist, l-shoulder, l-elbow, l-wrist, mid-hip)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    for p in (a.out, json_path(a.out)):
        check_replaceable(p)
    weights = [float(w) for w in a.joint_weights.split(",")]
    if len(weights) != 8 or any(not math.isfinite(w) or w < 0 for w in weights) or sum(weights) == 0:
        ap.error("--joint-weights takes 8 weights of 0 or more, not all 0, comma-separated")
    # Mirroring swaps the arms, so a weight per arm must be the same on both.
    if any(weights[i] != weights[MIRROR[i]] for i in range(8)):
        ap.error("--joint-weights must weigh the right and left arm's joints alike (mirroring swaps them)")
    joint_w = torch.tensor(weights, dtype=torch.float32)[None, :, None]
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    torch.set_num_threads(2)
    parts = [load(p, hold_outfit=a.hold_outfit) for p in a.train]
    raw = np.concatenate([p[0] for p in parts])
    rig = np.concatenate([p[1] for p in parts])
    blaze = np.concatenate([p[2] for p in parts])
    vraw, vrig, vblaze, vkind, vright = load(a.val, only_outfit=a.hold_outfit)
    x_all, y_all = to_tensor(raw), torch.from_numpy(rig)
    b_all, c_all = bases(blaze)
    if not a.heatmaps:
        b_all = torch.zeros_like(b_all)
    vx = to_tensor(vraw)
    vb, vc = bases(vblaze)
    if not a.heatmaps:
        vb = torch.zeros_like(vb)
    net = Net(11 if a.heatmaps else 3)
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=1e-4)
    steps = a.epochs * math.ceil(len(x_all) / a.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=steps, pct_start=0.15)
    g = torch.Generator().manual_seed(a.seed)
    t0 = time.time()

    def predict():
        net.eval()
        with torch.no_grad():
            out = [net(net_input(vx[i:i + 256], vb[i:i + 256], vc[i:i + 256], a.heatmaps)).view(-1, 8, 2) + vb[i:i + 256]
                   for i in range(0, len(vx), 256)]
        return torch.cat(out).numpy()

    for ep in range(a.epochs):
        net.train()
        perm = torch.randperm(len(x_all), generator=g)
        tot = 0.0
        for i in range(0, len(perm), a.batch):
            b = perm[i:i + a.batch]
            x, y, base, conf = augment(x_all[b], y_all[b], b_all[b], c_all[b], g)
            if not a.heatmaps:
                base = torch.zeros_like(base)
            pred = net(net_input(x, base, conf, a.heatmaps)).view(-1, 8, 2) + base
            loss = (F.smooth_l1_loss(pred, y, beta=0.01, reduction="none") * joint_w).sum() / (joint_w.sum() * 2 * len(b))
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot += loss.item() * len(b)
        vp = predict()
        ve = np.median(np.linalg.norm(vp - vrig, axis=2)) * 3
        print(f"epoch {ep + 1}: train loss {tot / len(perm):.5f}, val median {ve:.4f} torso lengths, {time.time() - t0:.0f} s", flush=True)
    summary = report("validation", vp, vrig, vblaze, vkind, vright)
    cfg = {"command": vars(a), "train_crops": int(len(x_all)), "seconds": round(time.time() - t0), "validation": summary}
    export(Export(net), torch.zeros(1, 11 if a.heatmaps else 3, SIDE, SIDE), a.out, "crop", "joints", cfg)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
