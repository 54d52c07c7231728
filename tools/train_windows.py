#!/usr/bin/env python3
"""Trains deixis's window detector and exports it to ONNX.

A small anchor-free one-stage detector (FCOS-like, one stride-8 head on a
light FPN), trained from scratch on ../shared/data/facades/train (classes 0
window and 4 window covered by an advertisement, both "window") and on the
further folders given (--train: all of it; --train-fifths: all but the
held-out fifth, for a folder without its own split such as the CMP base).
Inference is Rust (deixis detect): the exported graph ends in the YOLOv8
output layout [1, 4 + 1, N] (cx, cy, w, h in input pixels, sigmoid score),
so the same decoder reads it as any ultralytics export.

    python3 -m venv /tmp/t && /tmp/t/bin/pip install -r tools/requirements-train.txt
    deixis render --facades 600 --seed 1 --out renders/facades-train
    /tmp/t/bin/python tools/train_windows.py --epochs 30 --size 288 \
        --train renders/facades-train --train-fifths ../shared/data/facades-cmp \
        --scale 0.35 1.6 --perspective 6e-4 --noise 0.04 \
        --out crates/deixis-vision/weights/windows.onnx

--dusk P (off by default) darkens and tints a share P of the training
photos as at dusk (README, "At dusk"); --haze P sees a share P through
haze or smoke. --arch s4 moves the output to stride 4, and --init FILE.pt
--init-partial starts it from fpn3x3 weights (README, "One photo in 75").

That command made the shipped weights (2553 s on 2 cores; 1407 photos,
30 412 windows). Everything is seeded (--seed 7) and deterministic. The
config is written beside the model (the shipped windows.json adds the
held-out figures from `deixis detect --eval`).
"""
import argparse
import glob
import json
import math
import os
import pickle
import random
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

WINDOW_CLASSES = (0, 4)
# Augmentation (set from the command line): the scale range of the random
# homography, its perspective terms, and the largest sensor noise (0–1).
SCALE = (0.55, 1.6)
PERSPECTIVE = 4e-4
NOISE = 0.0
# The share of photos made dusk-dark (0: none).
DUSK = 0.0
# The share of photos seen through haze or smoke (0: none).
HAZE = 0.0


def held_out(i):
    """The held-out fifth of a folder without its own split: the 5th, 10th, …
    photo in name order (as `deixis detect --eval DIR --held-out` scores)."""
    return i % 5 == 4


def load_split(folder, size, classes=WINDOW_CLASSES, fifths=False):
    """Letterboxes every image to size x size (grey 114) once; boxes in
    pixels. With fifths, leaves the held-out fifth out."""
    imgs, boxes = [], []
    files = sorted(glob.glob(os.path.join(folder, "images", "*")))
    if fifths:
        files = [p for i, p in enumerate(files) if not held_out(i)]
    for p in files:
        im = Image.open(p).convert("RGB")
        w, h = im.size
        s = size / max(w, h)
        nw, nh = round(w * s), round(h * s)
        canvas = Image.new("RGB", (size, size), (114, 114, 114))
        px, py = (size - nw) // 2, (size - nh) // 2
        canvas.paste(im.resize((nw, nh), Image.BILINEAR), (px, py))
        imgs.append(np.asarray(canvas))
        stem = os.path.splitext(os.path.basename(p))[0]
        lf = os.path.join(folder, "labels", stem + ".txt")
        b = []
        if os.path.exists(lf):
            for line in open(lf):
                v = line.split()
                if len(v) >= 5 and int(v[0]) in classes:
                    cx, cy, bw, bh = (float(x) for x in v[1:5])
                    b.append([px + (cx - bw / 2) * nw, py + (cy - bh / 2) * nh,
                              px + (cx + bw / 2) * nw, py + (cy + bh / 2) * nh])
        boxes.append(np.array(b, dtype=np.float32).reshape(-1, 4))
    return np.stack(imgs), boxes


def conv(ci, co, s=1):
    return nn.Sequential(nn.Conv2d(ci, co, 3, s, 1, bias=False), nn.BatchNorm2d(co), nn.SiLU())


class Block(nn.Module):
    """Depthwise-separable residual block."""

    def __init__(self, c):
        super().__init__()
        self.dw = nn.Sequential(nn.Conv2d(c, c, 3, 1, 1, groups=c, bias=False), nn.BatchNorm2d(c), nn.SiLU())
        self.pw = nn.Sequential(nn.Conv2d(c, c, 1, bias=False), nn.BatchNorm2d(c), nn.SiLU())

    def forward(self, x):
        return x + self.pw(self.dw(x))


def sep(ci, co):
    """A cheap 3x3: 1x1 to co channels, then a depthwise 3x3."""
    return nn.Sequential(nn.Conv2d(ci, co, 1, bias=False), nn.BatchNorm2d(co), nn.SiLU(),
                         nn.Conv2d(co, co, 3, 1, 1, groups=co, bias=False), nn.BatchNorm2d(co), nn.SiLU())


def reduced(ci, co, mid):
    """A 3x3 on fewer channels: 1x1 from ci to mid, then a full 3x3 to co."""
    return nn.Sequential(nn.Conv2d(ci, mid, 1, bias=False), nn.BatchNorm2d(mid), nn.SiLU(), conv(mid, co))


def pointwise(ci, co):
    """A 1x1 convolution with BatchNorm and SiLU."""
    return nn.Sequential(nn.Conv2d(ci, co, 1, bias=False), nn.BatchNorm2d(co), nn.SiLU())


def down(ci, co):
    """A cheap stride-2 3x3: depthwise 3x3 at stride 2, then 1x1 to co channels."""
    return nn.Sequential(nn.Conv2d(ci, ci, 3, 2, 1, groups=ci, bias=False), nn.BatchNorm2d(ci), nn.SiLU(),
                         nn.Conv2d(ci, co, 1, bias=False), nn.BatchNorm2d(co), nn.SiLU())


ARCHS = ["fpn3x3", "fpnsep", "stemsep", "allsep", "lite", "s4"]


class Net(nn.Module):
    """arch "fpn3x3" (the stop-15 weights): full 3x3 convolutions in the FPN
    and the head, which at stride 8 are two thirds of the compute;
    "fpnsep": the same backbone with the FPN's and the head's 3x3s made
    separable (1x1 then depthwise), about half the compute, so that a larger
    input fits the same time; "stemsep": "fpnsep" with the backbone's
    second stride-2 3x3 (s4, which tract runs as a slow direct convolution)
    made separable too (depthwise at stride 2, then 1x1); "allsep": every
    stride-2 3x3 after the first so. The last two fit 15 ms at 512 x 288 on
    tract and lose 0.06-0.08 AP50 on CMP (README, "The input side").
    "lite" keeps full 3x3s (which tract runs as matrix products) but on
    fewer channels: each lateral first reduces its concatenation by a 1x1
    (to `head` channels at stride 8, 64 at stride 16), the stride-8 path is
    `head` channels wide (48 by default) and s4 is "stemsep"'s: 323 M
    multiply-adds at 512 x 288 (289 M at 40, 260 M at 32) against 619 M.
    Trained at 40 and 32, it loses 0.05-0.06 AP50 on CMP as the other two
    do (README, "The input side").
    "s4" is "fpn3x3" with its output moved to stride 4, for windows a few
    pixels wide: the stride-8 head's features, reduced by a 1x1 to 32
    channels, upsampled and added to a 1x1 of the backbone's stride-4
    features, then a depthwise 3x3, a 1x1 and the output 1x1 (about 15 M
    multiply-adds more at 352 x 224). Its other layers are named as in
    "fpn3x3", so `--init-partial` starts it from "fpn3x3" weights."""
    STRIDE = 8

    def __init__(self, w=(16, 32, 64, 96, 128), arch="fpn3x3", head=48):
        super().__init__()
        self.stride = 4 if arch == "s4" else Net.STRIDE
        self.s2 = conv(3, w[0], 2)
        full = lambda ci, co: conv(ci, co, 2)  # noqa: E731
        d4 = down if arch in ("stemsep", "allsep", "lite") else full
        d2 = down if arch == "allsep" else full
        self.s4 = nn.Sequential(d4(w[0], w[1]), Block(w[1]))
        self.s8 = nn.Sequential(d2(w[1], w[2]), Block(w[2]), Block(w[2]))
        self.s16 = nn.Sequential(d2(w[2], w[3]), Block(w[3]), Block(w[3]))
        self.s32 = nn.Sequential(d2(w[3], w[4]), Block(w[4]), Block(w[4]))
        if arch == "lite":
            self.lat16 = reduced(w[4] + w[3], w[3], 64)
            self.lat8 = reduced(w[3] + w[2], head, head)
            self.head = nn.Sequential(conv(head, head), Block(head), nn.Conv2d(head, 5, 1))
        elif arch == "s4":
            self.lat16 = conv(w[4] + w[3], w[3])
            self.lat8 = conv(w[3] + w[2], 64)
            self.head = nn.Sequential(conv(64, 64), Block(64))
            self.red8 = pointwise(64, 32)
            self.lat4 = pointwise(w[1], 32)
            self.head4 = nn.Sequential(nn.Conv2d(32, 32, 3, 1, 1, groups=32, bias=False), nn.BatchNorm2d(32), nn.SiLU(),
                                       pointwise(32, 32), nn.Conv2d(32, 5, 1))
        else:
            c3 = conv if arch == "fpn3x3" else sep
            self.lat16 = c3(w[4] + w[3], w[3])
            self.lat8 = c3(w[3] + w[2], 64)
            self.head = nn.Sequential(c3(64, 64), Block(64), nn.Conv2d(64, 5, 1))
        out = self.head4 if arch == "s4" else self.head
        nn.init.constant_(out[-1].bias[:1], -4.0)

    def raw(self, x):
        x4 = self.s4(self.s2(x))
        x8 = self.s8(x4)
        x16 = self.s16(x8)
        x32 = self.s32(x16)
        p16 = self.lat16(torch.cat([F.interpolate(x32, scale_factor=2.0, mode="nearest"), x16], 1))
        p8 = self.lat8(torch.cat([F.interpolate(p16, scale_factor=2.0, mode="nearest"), x8], 1))
        h = self.head(p8)
        if self.stride == 4:
            h = F.interpolate(self.red8(h), scale_factor=2.0, mode="nearest") + self.lat4(x4)
            return self.head4(h)  # [B, 5, H/4, W/4]
        return h  # [B, 5, H/8, W/8]: score logit, l t r b (log, stride units)


class Export(nn.Module):
    """The trained net with decoding to the YOLOv8 layout [1, 5, N]. The
    input's height and width are free (multiples of 32): the cells' centres
    come from the head's own shape, so one file serves every input shape."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        raw = self.net.raw(x)  # [1, 5, h, w]
        h, w = raw.shape[2], raw.shape[3]
        st = self.net.stride
        ys = (torch.arange(h, dtype=torch.float32) + 0.5) * st
        xs = (torch.arange(w, dtype=torch.float32) + 0.5) * st
        cy = (ys[:, None] + 0.0 * xs[None, :]).reshape(-1)
        cx = (xs[None, :] + 0.0 * ys[:, None]).reshape(-1)
        o = raw.flatten(2)  # [1, 5, N]
        d = torch.exp(o[:, 1:5].clamp(max=6.0)) * st
        x1, y1, x2, y2 = cx - d[:, 0], cy - d[:, 1], cx + d[:, 2], cy + d[:, 3]
        return torch.stack([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1, torch.sigmoid(o[:, 0])], 1)


def export_onnx(net, size, path):
    """Writes the net (eval mode) as ONNX with a free input height and width;
    `size` is only the example input the graph is traced with."""
    torch.onnx.export(Export(net), torch.zeros(1, 3, size, size), path, input_names=["images"],
                      output_names=["output0"], opset_version=13, dynamo=False,
                      dynamic_axes={"images": {2: "height", 3: "width"}, "output0": {2: "cells"}})


def random_warp(rng, size):
    """A random homography output -> input: scale, shift, small rotation,
    perspective, flip (numpy 3x3)."""
    s = math.exp(rng.uniform(math.log(SCALE[0]), math.log(SCALE[1])))
    a = math.radians(rng.uniform(-6, 6))
    tx, ty = rng.uniform(-0.3, 0.3) * size, rng.uniform(-0.3, 0.3) * size
    c = size / 2
    flip = -1.0 if rng.random() < 0.5 else 1.0
    # output pixel -> centred -> rotate/scale/flip -> input pixel
    A = np.array([[flip * math.cos(a) / s, -math.sin(a) / s, 0], [math.sin(a) / s * flip, math.cos(a) / s, 0], [0, 0, 1]])
    T = np.array([[1, 0, c + tx], [0, 1, c + ty], [0, 0, 1]]) @ A @ np.array([[1, 0, -c], [0, 1, -c], [0, 0, 1]])
    P = np.eye(3)
    # Half the photos turned strongly (a rectified facade seen obliquely).
    k = PERSPECTIVE * (3.0 if rng.random() < 0.5 else 1.0)
    P[2, 0], P[2, 1] = rng.uniform(-k, k), rng.uniform(-k, k)
    return T @ P


def warp_batch(imgs, boxes, rng, size):
    """Applies a random homography per image (grid_sample) and moves the boxes."""
    n = imgs.shape[0]
    ys, xs = torch.meshgrid(torch.arange(size, dtype=torch.float32) + 0.5, torch.arange(size, dtype=torch.float32) + 0.5, indexing="ij")
    pts = torch.stack([xs.flatten(), ys.flatten(), torch.ones(size * size)], 0)  # [3, S*S]
    grids, out_boxes = [], []
    for i in range(n):
        H = random_warp(rng, size)
        src = torch.from_numpy(H).float() @ pts
        src = src[:2] / src[2:]
        grids.append((src.T.reshape(size, size, 2) / size) * 2 - 1)
        Hinv = np.linalg.inv(H)
        b = boxes[i]
        if len(b):
            corners = np.stack([np.stack([b[:, 0], b[:, 1]], 1), np.stack([b[:, 2], b[:, 1]], 1),
                                np.stack([b[:, 2], b[:, 3]], 1), np.stack([b[:, 0], b[:, 3]], 1)], 1)  # [K,4,2]
            c = np.concatenate([corners, np.ones((*corners.shape[:2], 1))], 2) @ Hinv.T
            c = c[..., :2] / c[..., 2:]
            nb = np.concatenate([c.min(1), c.max(1)], 1)
            area0 = (nb[:, 2] - nb[:, 0]) * (nb[:, 3] - nb[:, 1])
            nb = np.clip(nb, 0, size)
            area1 = (nb[:, 2] - nb[:, 0]) * (nb[:, 3] - nb[:, 1])
            keep = (area1 > 0.4 * np.maximum(area0, 1e-6)) & (nb[:, 2] - nb[:, 0] > 2) & (nb[:, 3] - nb[:, 1] > 2)
            out_boxes.append(nb[keep].astype(np.float32))
        else:
            out_boxes.append(b)
    x = imgs.permute(0, 3, 1, 2).float() / 255.0
    x = F.grid_sample(x - 114 / 255.0, torch.stack(grids), mode="bilinear", padding_mode="zeros", align_corners=False) + 114 / 255.0
    # Photometric: brightness, contrast, colour, blur.
    g = torch.from_numpy(rng.uniform(0.6, 1.4, (n, 1, 1, 1))).float()
    bsh = torch.from_numpy(rng.uniform(-0.12, 0.12, (n, 1, 1, 1))).float()
    col = torch.from_numpy(rng.uniform(0.85, 1.15, (n, 3, 1, 1))).float()
    m = x.mean((1, 2, 3), keepdim=True)
    x = ((x - m) * g + m + bsh) * col
    if HAZE > 0:
        # Haze or smoke (Koschmieder's model): the photo seen through a
        # transmission t, the rest a light grey airlight, on a share HAZE of
        # the photos; low-contrast glass and far facades look so too.
        haze = torch.from_numpy(rng.random(n) < HAZE).view(n, 1, 1, 1)
        t = torch.from_numpy(rng.uniform(0.35, 0.9, (n, 1, 1, 1))).float()
        air = torch.from_numpy(rng.uniform(0.55, 0.95, (n, 1, 1, 1)) * rng.uniform(0.92, 1.08, (n, 3, 1, 1))).float()
        x = torch.where(haze, x * t + air * (1 - t), x)
    if DUSK > 0:
        # Dusk and night: darker and bluer, the dark tones more so (a gamma),
        # on a share DUSK of the photos.
        dusk = torch.from_numpy(rng.random(n) < DUSK).view(n, 1, 1, 1)
        gam = torch.from_numpy(rng.uniform(1.2, 2.4, (n, 1, 1, 1))).float()
        lvl = torch.from_numpy(rng.uniform(0.3, 0.9, (n, 1, 1, 1))).float()
        tint = torch.from_numpy(np.stack([rng.uniform(0.7, 1.0, n), rng.uniform(0.85, 1.0, n),
                                          rng.uniform(1.0, 1.2, n)], 1).reshape(n, 3, 1, 1)).float()
        x = torch.where(dusk, x.clamp(0, 1) ** gam * lvl * tint, x)
    blur = torch.from_numpy(rng.random(n) < 0.3)
    if blur.any():
        k = torch.ones(3, 1, 3, 3) / 9.0
        xb = F.conv2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), k, groups=3)
        x = torch.where(blur.view(n, 1, 1, 1), xb, x)
    if NOISE > 0:
        sig = torch.from_numpy(rng.uniform(0, NOISE, (n, 1, 1, 1))).float()
        x = x + sig * torch.from_numpy(rng.standard_normal(x.shape)).float()
    return x.clamp(0, 1), out_boxes


def targets(boxes, size, stride=Net.STRIDE):
    """Per output cell (of `stride` px): positive if its centre lies in a
    box's central region (radius 1.5 cells, clipped to the box) — the
    smallest such box."""
    g = size // stride
    c = (torch.arange(g, dtype=torch.float32) + 0.5) * stride
    cy, cx = torch.meshgrid(c, c, indexing="ij")
    n = len(boxes)
    pos = torch.zeros(n, g, g, dtype=torch.bool)
    tb = torch.zeros(n, 4, g, g)
    for i, b in enumerate(boxes):
        if len(b) == 0:
            continue
        b = torch.from_numpy(b)
        area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
        bcx, bcy = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2
        r = 1.5 * stride
        inside = ((cx[None] > torch.maximum(b[:, 0], bcx - r)[:, None, None]) & (cx[None] < torch.minimum(b[:, 2], bcx + r)[:, None, None]) &
                  (cy[None] > torch.maximum(b[:, 1], bcy - r)[:, None, None]) & (cy[None] < torch.minimum(b[:, 3], bcy + r)[:, None, None]))
        # The cell holding each centre is always positive (tiny windows).
        for k in range(len(b)):
            gx, gy = int(bcx[k] // stride), int(bcy[k] // stride)
            if 0 <= gx < g and 0 <= gy < g:
                inside[k, gy, gx] = True
        a = torch.where(inside, area[:, None, None], torch.full_like(inside, float("inf"), dtype=torch.float32))
        best = a.argmin(0)
        pos[i] = inside.any(0)
        tb[i] = b[best].permute(2, 0, 1)
    return pos, tb


def giou(p, t):
    ix1, iy1 = torch.maximum(p[:, 0], t[:, 0]), torch.maximum(p[:, 1], t[:, 1])
    ix2, iy2 = torch.minimum(p[:, 2], t[:, 2]), torch.minimum(p[:, 3], t[:, 3])
    inter = (ix2 - ix1).clamp(0) * (iy2 - iy1).clamp(0)
    ap = (p[:, 2] - p[:, 0]) * (p[:, 3] - p[:, 1])
    at = (t[:, 2] - t[:, 0]) * (t[:, 3] - t[:, 1])
    union = ap + at - inter + 1e-6
    iou = inter / union
    cx1, cy1 = torch.minimum(p[:, 0], t[:, 0]), torch.minimum(p[:, 1], t[:, 1])
    cx2, cy2 = torch.maximum(p[:, 2], t[:, 2]), torch.maximum(p[:, 3], t[:, 3])
    enc = (cx2 - cx1) * (cy2 - cy1) + 1e-6
    return iou - (enc - union) / enc, iou


def loss_fn(raw, pos, tb, stride=Net.STRIDE):
    n, _, g, _ = raw.shape
    c = (torch.arange(g, dtype=torch.float32) + 0.5) * stride
    cy, cx = torch.meshgrid(c, c, indexing="ij")
    d = torch.exp(raw[:, 1:5].clamp(max=6.0)) * stride
    pb = torch.stack([cx - d[:, 0], cy - d[:, 1], cx + d[:, 2], cy + d[:, 3]], 1)
    logit = raw[:, 0]
    npos = max(int(pos.sum()), 1)
    target = torch.zeros_like(logit)
    box_loss = torch.zeros(())
    if pos.any():
        p = pb.permute(0, 2, 3, 1)[pos]
        t = tb.permute(0, 2, 3, 1)[pos]
        gi, iou = giou(p, t)
        box_loss = (1 - gi).sum() / npos
        target[pos] = iou.detach().clamp(0.05, 1.0)  # IoU-aware score
    # Quality focal loss (varifocal-like): BCE to the soft target, focused.
    prob = torch.sigmoid(logit)
    weight = torch.where(target > 0, target, prob.detach() ** 2 * 0.75)
    cls_loss = (F.binary_cross_entropy_with_logits(logit, target, reduction="none") * weight).sum() / npos
    return cls_loss + 2.0 * box_loss, cls_loss.item(), box_loss.item()


def distill_loss(raw, teacher_raw):
    """Knowledge distillation from a teacher's raw output on the same batch:
    BCE of the student's score to the teacher's score on every cell, and
    the L1 distance of the box's log distances weighted by the teacher's
    score (normalised by that weight's sum)."""
    ts = torch.sigmoid(teacher_raw[:, 0])
    w = ts.sum().clamp(min=1.0)
    cls = F.binary_cross_entropy_with_logits(raw[:, 0], ts, reduction="sum") / w
    box = (ts * (raw[:, 1:5] - teacher_raw[:, 1:5]).abs().sum(1)).sum() / w
    return cls + box


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="../shared/data/facades")
    ap.add_argument("--out", default="models/windows.onnx")
    ap.add_argument("--size", type=int, default=320)
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--train", action="append", default=[], metavar="DIR",
                    help="a further folder in YOLO layout to train on, all of it (class 0 is a window)")
    ap.add_argument("--train-fifths", action="append", default=[], metavar="DIR",
                    help="a further folder without a split: trains on all but its held-out fifth "
                         "(given twice, its photos count twice in each epoch)")
    ap.add_argument("--scale", type=float, nargs=2, default=[0.55, 1.6])
    ap.add_argument("--perspective", type=float, default=4e-4)
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--dusk", type=float, default=0.0,
                    help="share of photos darkened and tinted blue as at dusk (gamma 1.2-2.4, level 0.3-0.9)")
    ap.add_argument("--haze", type=float, default=0.0,
                    help="the share of training photos seen through haze or smoke (off by default)")
    ap.add_argument("--arch", choices=ARCHS, default="fpn3x3")
    ap.add_argument("--head", type=int, default=48, help='the stride-8 width of arch "lite"')
    ap.add_argument("--teacher", metavar="ONNX",
                    help="also learn from this trained model's outputs (one of this script's, arch fpn3x3)")
    ap.add_argument("--teacher-weight", type=float, default=1.0)
    ap.add_argument("--init", metavar="PT",
                    help="start from these weights (a .pt this script wrote, of the same --arch and --head): a fine-tune")
    ap.add_argument("--init-partial", action="store_true",
                    help="with --init: take only the layers whose names and shapes match (e.g. --arch s4 from fpn3x3 weights); the others start fresh")
    a = ap.parse_args()
    if not 0.0 <= a.dusk <= 1.0:
        ap.error(f"--dusk {a.dusk}: a share, from 0 to 1")
    if not 8 <= a.head <= 256:
        ap.error(f"--head {a.head}: from 8 to 256 channels")
    if not 0.0 <= a.haze <= 1.0:
        ap.error(f"--haze {a.haze}: a share, from 0 to 1")
    if a.init_partial and not a.init:
        ap.error("--init-partial needs --init")
    if a.teacher and a.arch == "s4":
        ap.error("--teacher: the teacher's stride-8 output does not match --arch s4's stride 4")
    if a.init and not os.path.isfile(a.init):
        ap.error(f"--init {a.init}: not a regular file")
    global SCALE, PERSPECTIVE, NOISE, DUSK, HAZE
    SCALE, PERSPECTIVE, NOISE, DUSK, HAZE = tuple(a.scale), a.perspective, a.noise, a.dusk, a.haze
    random.seed(a.seed)
    np.random.seed(a.seed)
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(a.seed)
    t0 = time.time()
    parts = [(os.path.join(a.data, "train"), WINDOW_CLASSES, False)]
    parts += [(d, (0,), False) for d in a.train] + [(d, (0,), True) for d in a.train_fifths]
    all_imgs, boxes, sources = [], [], []
    for d, classes, fifths in parts:
        im, bx = load_split(d, a.size, classes, fifths)
        print(f"{d}: {len(bx)} images, {sum(len(b) for b in bx)} windows", flush=True)
        sources.append(dict(folder=d, photos=len(bx), windows=int(sum(len(b) for b in bx)),
                            held_out_fifth_left_out=fifths))
        all_imgs.append(im)
        boxes += bx
    imgs = torch.from_numpy(np.concatenate(all_imgs))
    print(f"{len(boxes)} training images, {sum(len(b) for b in boxes)} windows, cached in {time.time() - t0:.1f} s", flush=True)
    net = Net(arch=a.arch, head=a.head)
    if a.init:
        try:
            state = torch.load(a.init, map_location="cpu", weights_only=True)
            if a.init_partial:
                if not isinstance(state, dict):
                    raise ValueError("not a dictionary of tensors")
                own = net.state_dict()
                taken = {k: v for k, v in state.items() if k in own and getattr(v, "shape", None) == own[k].shape}
                if not taken:
                    raise ValueError("no layer matches")
                net.load_state_dict(taken, strict=False)
                fresh = sorted({k.split(".")[0] for k in own if k not in taken})
                print(f"took {len(taken)} of {len(own)} tensors; fresh: {', '.join(fresh) or 'none'}", flush=True)
            else:
                net.load_state_dict(state)
        except (RuntimeError, KeyError, ValueError, EOFError, OSError, pickle.UnpicklingError) as e:
            raise SystemExit(f"--init {a.init}: not weights of --arch {a.arch} --head {a.head} ({e})")
        print(f"starting from {a.init}", flush=True)
    teacher = None
    if a.teacher:
        import onnx
        import reexport_windows
        teacher = reexport_windows.rebuilt(onnx.load(a.teacher), "fpn3x3")
        for p in teacher.parameters():
            p.requires_grad_(False)
    print(f"{sum(p.numel() for p in net.parameters())} parameters", flush=True)
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=5e-4)
    steps = a.epochs * math.ceil(len(boxes) / a.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=steps, pct_start=0.1)
    losses = []
    bn_buffers = [b for m in net.modules() if isinstance(m, nn.BatchNorm2d) for b in (m.running_mean, m.running_var)]
    for ep in range(a.epochs):
        net.train()
        order = rng.permutation(len(boxes))
        tot = [0.0, 0.0, 0]
        skipped = 0
        te = time.time()
        for k in range(0, len(order), a.batch):
            idx = order[k:k + a.batch]
            x, bx = warp_batch(imgs[idx], [boxes[i] for i in idx], rng, a.size)
            pos, tb = targets(bx, a.size, net.stride)
            # BatchNorm's running statistics move in the forward pass, before
            # the loss is known: kept so that a skipped batch leaves none.
            stats = [b.clone() for b in bn_buffers]
            raw = net.raw(x)
            loss, lc, lb = loss_fn(raw, pos, tb, net.stride)
            if teacher is not None:
                with torch.no_grad():
                    traw = teacher.raw(x)
                loss = loss + a.teacher_weight * distill_loss(raw, traw)
            opt.zero_grad()
            loss.backward()
            gn = torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
            if not (torch.isfinite(loss) and torch.isfinite(gn)):
                # One infinite gradient would turn every weight into NaN
                # (clipping multiplies it by 0), and one non-finite batch
                # mean every running statistic: skip the batch, say so.
                with torch.no_grad():
                    for b, v in zip(bn_buffers, stats):
                        b.copy_(v)
                skipped += 1
                sched.step()
                continue
            opt.step()
            sched.step()
            tot[0] += lc
            tot[1] += lb
            tot[2] += 1
        line = f"epoch {ep + 1}/{a.epochs}: cls {tot[0] / max(tot[2], 1):.3f} box {tot[1] / max(tot[2], 1):.3f} ({time.time() - te:.1f} s)"
        if skipped:
            line += f", {skipped} batches skipped (non-finite loss or gradient)"
        losses.append(line)
        print(line, flush=True)
    net.eval()
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    # The weights before BatchNorm is folded into the convolutions, so that
    # the same net can be exported at another input size without training.
    bad = [n for n, t in net.state_dict().items() if t.is_floating_point() and not torch.isfinite(t).all()]
    if bad:
        raise SystemExit(f"non-finite weights after training: {bad[:4]}")
    stem = os.path.splitext(a.out)[0]
    for target in (a.out, stem + ".pt", stem + ".json"):
        if os.path.exists(target) and not os.path.isfile(target):
            raise SystemExit(f"{target} exists and is not a regular file: not replaced")
    # Each file is written beside its name and renamed into place, so that an
    # interrupted run leaves the previous files whole.
    torch.save(net.state_dict(), stem + ".pt.part")
    export_onnx(net, a.size, a.out + ".part")
    cfg = dict(vars(a), model=f"fcos-lite stride {net.stride}, light FPN ({a.arch})", parameters=sum(p.numel() for p in net.parameters()),
               classes="window (labels 0 and 4 of --data, 0 of the others)", sources=sources,
               train_seconds=round(time.time() - t0), torch=torch.__version__, epoch_losses=losses)
    with open(stem + ".json.part", "w") as f:
        json.dump(cfg, f, indent=1)
    for target in (stem + ".pt", a.out, stem + ".json"):
        os.replace(target + ".part", target)
    print(f"wrote {a.out} after {time.time() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
