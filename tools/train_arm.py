#!/usr/bin/env python3
"""Trains an arm model for deixis and exports it to ONNX: a network that
reads a small crop around one arm, taken from the upper-body refiner's crop
(deixis_vision::refine), and says where the rig's shoulder, elbow and wrist
of that arm lie.

The refiner's crop (128 x 128, three torso lengths on a side, centred on
BlazePose's neck) sees a foreshortened arm as a few tens of pixels, and its
wrist is no better than BlazePose's. The arm crop is centred on the middle
of BlazePose's shoulder -> wrist, ARM_MIN_SIDE..ARM_MAX_SIDE of the
refiner's crop on a side (ARM_SPAN times the arm's image length), sampled
bilinearly from the refiner's crop to ARM_SIDE^2 pixels (zeros outside),
and mirrored for a left arm so that every arm looks like a right one. With
the pixels come BlazePose's shoulder, elbow and wrist as heat maps (a
Gaussian of HEAT_SIGMA arm-crop pixels at each, times its confidence). The
six outputs are the rig's shoulder, elbow and wrist as offsets from
BlazePose's, in units of the arm crop's side (x mirrored back for a left
arm).

    /tmp/t/bin/python tools/train_arm.py --train d11 d12 --val v19 --refiner crates/deixis-vision/weights/refiner.onnx --out arm.onnx

An experiment, not shipped: measured through the pixel-level chain its
wrists did not raise Table 2 or Table 3 (README, "An arm model, tried and
not kept"), so no weights and no Rust inference for it are in the tree.

The data are `refiner_data`'s (`cargo run --release -p deixis-pipeline
--example refiner_data -- PEOPLE SEED OUT`). Both arms of every crop are
samples. The report compares, on the validation people's pointing arms,
the shoulder -> wrist vector (what the ray reads) of BlazePose, of
BlazePose's wrist from the refiner's shoulder, and of the arm model, each
against the rig's, in torso lengths. Seeded and deterministic on the CPU.
"""
import argparse
import math
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import train_refiner as tr

ARM_SIDE = 64
ARM_MIN_SIDE = 0.4
ARM_MAX_SIDE = 0.9
ARM_SPAN = 1.6
HEAT_SIGMA = 1.5
# Indices into the refiner's joints 1-8: (shoulder, elbow, wrist) per arm.
ARMS = {1: [1, 2, 3], 0: [4, 5, 6]}


def arm_crops(raw_x, blaze, rig, right_flags):
    """For each crop and arm (right = 1, left = 0) with BlazePose's
    shoulder and wrist there: the arm crop's centre and side (refiner-crop
    units), BlazePose's and the rig's three joints in arm-crop units (x
    mirrored for a left arm) and their confidences."""
    out = []
    for i in range(len(blaze)):
        for right in (1, 0):
            idx = ARMS[right]
            b = blaze[i, idx]
            if np.isnan(b[0, 0]) or np.isnan(b[2, 0]):
                continue
            c = (b[0, :2] + b[2, :2]) / 2
            span = np.linalg.norm(b[2, :2] - b[0, :2])
            side = float(np.clip(ARM_SPAN * span, ARM_MIN_SIDE, ARM_MAX_SIDE))
            sgn = 1.0 if right else -1.0

            def to_arm(p):
                q = (p - c) / side
                return np.array([q[0] * sgn, q[1]], np.float32)

            bb = np.zeros((3, 2), np.float32)
            bc = np.zeros(3, np.float32)
            for k in range(3):
                if not np.isnan(b[k, 0]):
                    bb[k] = to_arm(b[k, :2])
                    bc[k] = b[k, 2]
            rr = np.stack([to_arm(rig[i, j]) for j in idx]) if rig is not None else np.zeros((3, 2), np.float32)
            out.append((i, right, c.astype(np.float32), side, bb, bc, rr))
    return out


def sample(x128, cs, sides, rights):
    """x128: N x 3 x 128 x 128; cs: N x 2; sides, rights: N -> N x 3 x A x A."""
    n = x128.shape[0]
    sgn = torch.where(rights > 0, 1.0, -1.0)
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0] = sides * sgn
    theta[:, 1, 1] = sides
    theta[:, :, 2] = 2 * cs
    grid = F.affine_grid(theta, (n, 3, ARM_SIDE, ARM_SIDE), align_corners=False)
    return F.grid_sample(x128, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


def heat(base, conf):
    return tr.heatmaps(base, conf, ARM_SIDE, HEAT_SIGMA)


# The arm model's convolutions (out channels, stride): 64 px down to 4.
ARM_LAYERS = [(32, 1), (32, 2), (64, 1), (64, 2), (96, 1), (96, 2), (128, 1), (128, 2)]


def tensors(parts):
    """parts: [(raw, rig, blaze, kind, right)] -> dict of arm-sample tensors."""
    xs, cs, sides, rights, bb, bc, rr, kinds, pointing, src = [], [], [], [], [], [], [], [], [], []
    for pi, (raw, rig, blaze, kind, right) in enumerate(parts):
        for (i, r, c, side, b, conf, rgt) in arm_crops(None, blaze, rig, right):
            src.append((pi, i))
            cs.append(c)
            sides.append(side)
            rights.append(r)
            bb.append(b)
            bc.append(conf)
            rr.append(rgt)
            kinds.append(kind[i])
            pointing.append(kind[i] == 0 and right[i] == r)
    return {
        "src": src,
        "c": torch.tensor(np.array(cs)),
        "side": torch.tensor(np.array(sides, np.float32)),
        "right": torch.tensor(np.array(rights, np.float32)),
        "base": torch.tensor(np.array(bb)),
        "conf": torch.tensor(np.array(bc)),
        "rig": torch.tensor(np.array(rr)),
        "kind": np.array(kinds),
        "pointing": np.array(pointing),
    }


def batch_pixels(parts, d, sel):
    x = torch.stack([tr.to_tensor(parts[d["src"][k][0]][0][d["src"][k][1]:d["src"][k][1] + 1])[0] for k in sel])
    return sample(x, d["c"][sel], d["side"][sel], d["right"][sel])


def refined_shoulders(onnx_path, raw, blaze):
    """The shipped refiner's outputs (refiner-crop units), N x 8 x 2."""
    import onnxruntime as ort
    s = ort.InferenceSession(onnx_path)
    base, conf = tr.bases(blaze)
    out = []
    for i in range(len(raw)):
        x = torch.cat([tr.to_tensor(raw[i:i + 1]), tr.heatmaps(base[i:i + 1], conf[i:i + 1])], 1).numpy()
        out.append(s.run(None, {"crop": x})[0].reshape(-1, 8, 2) + base[i:i + 1].numpy())
    return np.concatenate(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", nargs="+", required=True)
    ap.add_argument("--val", required=True)
    ap.add_argument("--refiner", required=True, help="the shipped refiner's ONNX, for the baseline's shoulder")
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--vector-weight", type=float, default=1.0,
                    help="the loss's weight on the shoulder -> wrist vector, beside the three joints'")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    for p in (a.out, tr.json_path(a.out)):
        tr.check_replaceable(p)
    if not (math.isfinite(a.vector_weight) and a.vector_weight >= 0):
        ap.error("--vector-weight takes a finite number of 0 or more")
    if a.epochs < 1 or a.batch < 1 or not (math.isfinite(a.lr) and a.lr > 0):
        ap.error("--epochs and --batch take 1 or more, --lr a positive number")
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    torch.set_num_threads(2)
    parts = [tr.load(p) for p in a.train]
    vparts = [tr.load(a.val)]
    d, vd = tensors(parts), tensors(vparts)
    print(f"{len(d['src'])} training arms, {len(vd['src'])} validation arms ({vd['pointing'].sum()} pointing)", flush=True)
    vx = torch.cat([batch_pixels(vparts, vd, list(range(i, min(i + 256, len(vd['src']))))) for i in range(0, len(vd["src"]), 256)])
    net = tr.Net(6, ARM_LAYERS, 6)
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=1e-4)
    n = len(d["src"])
    steps = a.epochs * math.ceil(n / a.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=steps, pct_start=0.15)
    g = torch.Generator().manual_seed(a.seed)
    # All training pixels once, sampled at the arm crop without augmentation
    # of the crop's place; augmentation then moves the arm crop itself.
    t0 = time.time()

    def predict():
        net.eval()
        with torch.no_grad():
            out = []
            for i in range(0, len(vx), 256):
                s = slice(i, i + 256)
                inp = torch.cat([vx[s], heat(vd["base"][s], vd["conf"][s])], 1)
                out.append(net(inp).view(-1, 3, 2) + vd["base"][s])
        return torch.cat(out)

    for ep in range(a.epochs):
        net.train()
        perm = torch.randperm(n, generator=g)
        tot = 0.0
        for i in range(0, n, a.batch):
            b = perm[i:i + a.batch].tolist()
            m = len(b)
            # Jitter of the arm crop: scale and shift, in its own units.
            s = torch.exp((torch.rand(m, generator=g) - 0.5) * 2 * math.log(1.1))
            t = (torch.rand(m, 2, generator=g) - 0.5) * 0.1
            side = d["side"][b] * s
            sgn = torch.where(d["right"][b] > 0, 1.0, -1.0)
            c = d["c"][b] + t * d["side"][b][:, None] * torch.stack([sgn, torch.ones(m)], 1)
            x = torch.stack([tr.to_tensor(parts[d["src"][k][0]][0][d["src"][k][1]:d["src"][k][1] + 1])[0] for k in b])
            x = sample(x, c, side, d["right"][b])
            gain = 1 + (torch.rand(m, 3, 1, 1, generator=g) - 0.5) * 0.5
            bright = (torch.rand(m, 1, 1, 1, generator=g) - 0.5) * 0.3
            x = x * gain * (0.6 + 0.8 * torch.rand(m, 1, 1, 1, generator=g)) + bright
            x = (x + torch.randn(x.shape, generator=g) * 0.03 * torch.rand(m, 1, 1, 1, generator=g)).clamp(0, 1)
            # Points in the jittered crop: p' = (p - t) / s (arm-crop units).
            base = (d["base"][b] - t[:, None, :]) / s[:, None, None]
            base = torch.where((d["conf"][b] > 0)[..., None], base, torch.zeros_like(base))
            y = (d["rig"][b] - t[:, None, :]) / s[:, None, None]
            pred = net(torch.cat([x, heat(base, d["conf"][b])], 1)).view(-1, 3, 2) + base
            loss = F.smooth_l1_loss(pred, y, beta=0.01, reduction="sum") / (6 * m)
            vec = (pred[:, 2] - pred[:, 0]) - (y[:, 2] - y[:, 0])
            loss = loss + a.vector_weight * F.smooth_l1_loss(vec, torch.zeros_like(vec), beta=0.01, reduction="sum") / (2 * m)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot += loss.item() * m
        vp = predict()
        # Torso lengths: arm-crop units x side (refiner-crop units) x 3.
        tl = vd["side"][:, None] * 3
        ve = ((vp[:, 2] - vp[:, 0]) - (vd["rig"][:, 2] - vd["rig"][:, 0])).norm(dim=1) * tl[:, 0]
        pk = vd["pointing"]
        print(f"epoch {ep + 1}: train loss {tot / n:.5f}, val pointing vector median {np.median(ve.numpy()[pk]):.4f} torso lengths, {time.time() - t0:.0f} s", flush=True)
    vp = predict().numpy()
    # The report on the pointing arms, in torso lengths.
    raw, rig, blaze, kind, right = vparts[0]
    ref = refined_shoulders(a.refiner, raw, blaze)
    rows = []
    for k, (pi, i) in enumerate(vd["src"]):
        if not vd["pointing"][k]:
            continue
        r = int(vd["right"][k])
        si, ei, wi = ARMS[r]
        side, c = float(vd["side"][k]), vd["c"][k].numpy()
        sgn = 1.0 if r else -1.0

        def to_ref(p):
            return np.array([p[0] * sgn * side + c[0], p[1] * side + c[1]])

        rig_v = rig[i, wi] - rig[i, si]
        bp_v = blaze[i, wi, :2] - blaze[i, si, :2]
        refd_v = blaze[i, wi, :2] - ref[i, si]
        arm_v = to_ref(vp[k, 2]) - to_ref(vp[k, 0])
        arm_w_ref_s = to_ref(vp[k, 2]) - ref[i, si]
        wc = blaze[i, wi, 2]
        rows.append([np.linalg.norm(v - rig_v) * 3 for v in (bp_v, refd_v, arm_v, arm_w_ref_s)] + [wc])
    rows = np.array(rows)
    names = ["BlazePose", "BlazePose wrist, refiner shoulder", "arm model", "arm model wrist, refiner shoulder"]
    summary = {"pointing_arms": int(len(rows))}
    for sub, mask in [("all", np.ones(len(rows), bool)), ("wrist in sight (conf >= 0.5)", rows[:, 4] >= 0.5),
                      ("wrist hidden (conf < 0.5)", rows[:, 4] < 0.5)]:
        print(f"pointing arms, {sub} ({mask.sum()}): shoulder -> wrist vector error, torso lengths, median (90th)")
        summary[sub] = {}
        for j, nm in enumerate(names):
            e = rows[mask, j]
            print(f"  {nm:34s} {np.median(e):.4f} ({np.percentile(e, 90):.4f})")
            summary[sub][nm] = [float(np.median(e)), float(np.percentile(e, 90))]
    cfg = {"command": vars(a), "train_arms": n, "seconds": round(time.time() - t0), "validation": summary}
    tr.export(net, torch.zeros(1, 6, ARM_SIDE, ARM_SIDE), a.out, "arm", "joints", cfg)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
