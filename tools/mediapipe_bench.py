#!/usr/bin/env python3
"""Times MediaPipe's own Pose solution (mediapipe==0.10.14, model_complexity=1:
the same two models deixis runs) on the frame deixis's criterion benchmark
uses: frame 0 of ../shared/data/openpose/sign-video/video.mp4 resized to
856x480. Tracking mode (static_image_mode=False: the detector runs once, then
the region follows the landmarks) and still mode (detector every call).
Prints medians in milliseconds, to set beside `cargo bench -p deixis-vision
--features ort --bench pose` (pose/*/stage-tracking-856x480).

    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install -r tools/requirements-mediapipe.txt
    /tmp/mp/bin/python tools/mediapipe_bench.py [ROUNDS]
"""
import statistics
import sys
import time

import cv2
import mediapipe as mp

VIDEO = "../shared/data/openpose/sign-video/video.mp4"


def frame():
    cap = cv2.VideoCapture(VIDEO)
    ok, bgr = cap.read()
    if not ok:
        sys.exit(f"cannot read {VIDEO}")
    return cv2.cvtColor(cv2.resize(bgr, (856, 480), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)


def timed(static, img, rounds):
    with mp.solutions.pose.Pose(static_image_mode=static, model_complexity=1,
                                enable_segmentation=False, smooth_landmarks=False) as pose:
        for _ in range(10):
            res = pose.process(img)
        assert res.pose_landmarks, "nobody found in the benchmark frame"
        times = []
        for _ in range(rounds):
            t = time.perf_counter()
            pose.process(img)
            times.append((time.perf_counter() - t) * 1000.0)
    return statistics.median(times)


def main():
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    img = frame()
    print(f"mediapipe {mp.__version__}, 856x480, {rounds} rounds")
    print(f"tracking: median {timed(False, img, rounds):.2f} ms per frame")
    print(f"still:    median {timed(True, img, rounds):.2f} ms per frame")


if __name__ == "__main__":
    main()
