#!/usr/bin/env python3
"""Writes a dusk copy of a labelled folder (YOLO layout: images/, labels/),
to measure the window detector in light it was not scored in.

Each photo is darkened (value^1.8 x 0.55), tinted blue (R x 0.8, G x 0.9,
B x 1.1), given sensor noise (Gaussian, sigma 0.03 of full scale) and saved
as JPEG at quality 40; its labels are copied unchanged. Seeded (numpy's
default_rng(5)), so a second run writes the same bytes.

    /tmp/t/bin/python tools/dusk_copies.py ../shared/data/facades/val dusk/spb
    /tmp/t/bin/python tools/dusk_copies.py ../shared/data/facades-cmp dusk/cmp --held-out
    deixis detect --eval dusk/spb --truth-class 0,4
    deixis detect --eval dusk/cmp --truth-class 0

--held-out keeps only a folder's held-out fifth (the 5th, 10th, ... photo
in name order, as `deixis detect --eval DIR --held-out` scores), so the
copy of CMP is scored whole.
"""
import argparse
import glob
import os
import shutil

import numpy as np
from PIL import Image


def replace_whole(target, write):
    """Calls write(tmp) on a file beside target, then renames it over
    target: an interrupted run leaves no half-written file, and nothing but
    a regular file is replaced."""
    if os.path.exists(target) and not os.path.isfile(target):
        raise SystemExit(f"{target} exists and is not a regular file: not replaced")
    tmp = target + ".part"
    write(tmp)
    os.replace(tmp, target)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--held-out", action="store_true")
    a = ap.parse_args()
    if os.path.realpath(a.src) == os.path.realpath(a.dst):
        raise SystemExit("the copy would overwrite its source")
    rng = np.random.default_rng(5)
    for d in ("images", "labels"):
        os.makedirs(os.path.join(a.dst, d), exist_ok=True)
    files = sorted(glob.glob(os.path.join(a.src, "images", "*")))
    if a.held_out:
        files = [p for i, p in enumerate(files) if i % 5 == 4]
    tint = np.array([0.8, 0.9, 1.1], dtype=np.float32)
    for p in files:
        x = np.asarray(Image.open(p).convert("RGB")).astype(np.float32) / 255.0
        x = 0.55 * x ** 1.8 * tint + rng.normal(0.0, 0.03, x.shape)
        stem = os.path.splitext(os.path.basename(p))[0]
        out = (x.clip(0.0, 1.0) * 255.0).round().astype(np.uint8)
        replace_whole(os.path.join(a.dst, "images", stem + ".jpg"),
                      lambda t: Image.fromarray(out).save(t, format="JPEG", quality=40))
        label = os.path.join(a.src, "labels", stem + ".txt")
        if os.path.exists(label):
            replace_whole(os.path.join(a.dst, "labels", stem + ".txt"), lambda t: shutil.copyfile(label, t))
    print(f"{len(files)} photos into {a.dst}")


if __name__ == "__main__":
    main()
