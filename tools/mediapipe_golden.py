#!/usr/bin/env python3
"""Runs MediaPipe's own Pose solution (mediapipe==0.10.14, the wheel our
models come from) on still images and writes its landmarks as the golden file
deixis's pose stage is checked against (crates/deixis-vision/tests/).

    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install -r tools/requirements-mediapipe.txt
    /tmp/mp/bin/python tools/mediapipe_golden.py ../shared/data/people \
        > crates/deixis-vision/tests/data/mediapipe-people.json

Settings: static_image_mode=True (detector on every image, no smoothing),
model_complexity=1 (pose_landmark_full.tflite), min_detection_confidence=0.5.
Landmarks are written in pixels (normalised x times width, y times height).
"""
import json
import os
import sys

import cv2
import mediapipe as mp


def main():
    folder = sys.argv[1]
    out = {"mediapipe": mp.__version__, "model_complexity": 1, "images": []}
    with mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1,
                                enable_segmentation=False,
                                min_detection_confidence=0.5) as pose:
        for name in sorted(os.listdir(folder)):
            if not name.lower().endswith((".jpg", ".jpeg", ".png")):
                continue
            bgr = cv2.imread(os.path.join(folder, name))
            h, w = bgr.shape[:2]
            res = pose.process(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            entry = {"image": name, "width": w, "height": h, "landmarks": None}
            if res.pose_landmarks:
                entry["landmarks"] = [
                    [round(l.x * w, 3), round(l.y * h, 3), round(l.z * w, 3),
                     round(l.visibility, 4), round(l.presence, 4)]
                    for l in res.pose_landmarks.landmark]
                entry["world"] = [[round(l.x, 4), round(l.y, 4), round(l.z, 4)]
                                  for l in res.pose_world_landmarks.landmark]
            out["images"].append(entry)
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
