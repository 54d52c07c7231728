#!/usr/bin/env python3
"""deixis-slam's ORB and OpenCV's, timed in turns on the same frame.

Timings on a shared machine drift by tens of percent from minute to minute,
so one median of each, taken minutes apart, says little. This runs ROUNDS
rounds; in each, the median of RUNS extractions by deixis-slam
(`cargo run --release -p deixis-slam --example orb_time RUNS`: two threads,
then one) and right after it the median of RUNS by OpenCV (its default
threads, then one), and reports per-round ratios and their median.

    python3 -m venv /tmp/cvvenv
    /tmp/cvvenv/bin/pip install -r tools/requirements-opencv.txt
    cargo build --release -p deixis-slam --example orb_time
    /tmp/cvvenv/bin/python tools/orb_side_by_side.py
"""
import argparse
import pathlib
import re
import statistics
import subprocess
import time

import cv2

ROOT = pathlib.Path(__file__).resolve().parent.parent
IMAGE = ROOT.parent / "shared/data/slam/herz-jesu-p8/images/0000.jpg"


def opencv_median_ms(orb, img, runs):
    for _ in range(10):
        orb.detectAndCompute(img, None)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        orb.detectAndCompute(img, None)
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--image", help="a frame to use as is (both sides) instead of the Herz-Jesu photo resized")
    ap.add_argument("--binary", default=str(ROOT / "target/release/examples/orb_time"))
    a = ap.parse_args()
    img = cv2.imread(a.image or str(IMAGE), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SystemExit(f"cannot read {a.image or IMAGE}")
    if a.image is None:
        img = cv2.resize(img, (856, 480), interpolation=cv2.INTER_LINEAR)
    ours = [a.binary] + (["--image", a.image] if a.image else [])
    orb = cv2.ORB_create(nfeatures=1500, scaleFactor=1.2, nlevels=8, fastThreshold=20)
    default_threads = cv2.getNumThreads()
    rows = []
    for r in range(a.rounds):
        out = subprocess.run(ours + [str(a.runs)], check=True, capture_output=True, text=True).stdout
        m = re.search(r"median ([0-9.]+) ms on two threads, ([0-9.]+) ms on one", out)
        if m is None:
            raise SystemExit(f"unexpected output of {a.binary}: {out!r}")
        ours2, ours1 = float(m.group(1)), float(m.group(2))
        cv2.setNumThreads(default_threads)
        cv_default = opencv_median_ms(orb, img, a.runs)
        cv2.setNumThreads(1)
        cv_one = opencv_median_ms(orb, img, a.runs)
        rows.append((ours2, ours1, cv_default, cv_one))
        print(
            f"round {r + 1}: deixis {ours2:.2f} ms (2 threads) {ours1:.2f} ms (1); "
            f"opencv {cv_default:.2f} ms ({default_threads} threads) {cv_one:.2f} ms (1); "
            f"ratios {ours2 / cv_default:.2f} {ours1 / cv_one:.2f}"
        )
    med = lambda i: statistics.median(row[i] for row in rows)
    ratio = lambda i, j: statistics.median(row[i] / row[j] for row in rows)
    print(f"{a.image or 'Herz-Jesu 0000 resized'}, {img.shape[1]}x{img.shape[0]}")
    print(f"opencv {cv2.__version__}; {a.rounds} rounds of {a.runs} runs; medians over rounds:")
    print(f"  deixis-slam two threads {med(0):.2f} ms, one thread {med(1):.2f} ms")
    print(f"  opencv {default_threads} threads {med(2):.2f} ms, one thread {med(3):.2f} ms")
    print(f"  ratio deixis/opencv (median of per-round ratios): two threads {ratio(0, 2):.2f}, one thread {ratio(1, 3):.2f}")


if __name__ == "__main__":
    main()
