#!/usr/bin/env python3
"""OpenCV's ORB on the frame of `cargo bench -p deixis-slam --bench orb`.

The Herz-Jesu photo 0000 resized to 856x480 (bilinear), 1500 features,
8 levels, scale 1.2, FAST threshold 20: ORB-SLAM's settings, which are also
deixis-slam's defaults. Prints the median of `--runs` timed runs of
detectAndCompute, with OpenCV's default threads and with one thread.

    python3 -m venv /tmp/cvvenv
    /tmp/cvvenv/bin/pip install -r tools/requirements-opencv.txt
    /tmp/cvvenv/bin/python tools/opencv_orb_bench.py
"""
import argparse
import pathlib
import statistics
import time

import cv2

ROOT = pathlib.Path(__file__).resolve().parent.parent
DEFAULT = ROOT.parent / "shared/data/slam/herz-jesu-p8/images/0000.jpg"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--image", default=str(DEFAULT))
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--features", type=int, default=1500)
    a = ap.parse_args()
    img = cv2.imread(a.image, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SystemExit(f"cannot read {a.image}")
    img = cv2.resize(img, (856, 480), interpolation=cv2.INTER_LINEAR)
    orb = cv2.ORB_create(nfeatures=a.features, scaleFactor=1.2, nlevels=8, fastThreshold=20)
    print(f"opencv {cv2.__version__}, {img.shape[1]}x{img.shape[0]}, {a.features} features wanted")
    for threads in [cv2.getNumThreads(), 1]:
        cv2.setNumThreads(threads)
        for _ in range(10):
            orb.detectAndCompute(img, None)
        times = []
        for _ in range(a.runs):
            t0 = time.perf_counter()
            kps, _ = orb.detectAndCompute(img, None)
            times.append(time.perf_counter() - t0)
        print(f"threads {threads}: median {1000 * statistics.median(times):.2f} ms over {a.runs} runs, {len(kps)} features")


if __name__ == "__main__":
    main()
