#!/usr/bin/env python3
"""Reference data for hvs-control's lens-distortion model: OpenCV's projectPoints (distortion)
and undistortPoints (its inverse, with criteria that iterate it to convergence) on random points over the image,
for a ZED-like lens and a strongly distorting one (plumb-bob k1, k2, p1, p2, k3).

Run from the repository root (OpenCV from PyPI):
    /tmp/venv-vision/bin/python control/tests/reference/undistort_reference.py
"""
import json
import os

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
rng = np.random.default_rng(7)
K = np.array([[700.0, 0, 640.0], [0, 702.0, 361.0], [0, 0, 1]])
LENSES = {
    "zed_like": [-0.17, 0.025, 3e-4, -2e-4, 0.0],
    "strong": [-0.32, 0.12, 1e-3, -8e-4, -0.02],
}
cases = []
for name, d in LENSES.items():
    dist = np.array(d)
    # Ideal (undistorted) normalized points over the field of view of a 1280x720 image.
    ideal = np.column_stack([rng.uniform(-0.85, 0.85, 200), rng.uniform(-0.48, 0.48, 200)])
    obj = np.column_stack([ideal, np.ones(len(ideal))])
    distorted, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, dist)
    distorted = distorted.reshape(-1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    undist = cv2.undistortPoints(distorted.reshape(-1, 1, 2), K, dist, None, None, K, crit).reshape(-1, 2)
    undist_default = cv2.undistortPoints(distorted.reshape(-1, 1, 2), K, dist, None, K).reshape(-1, 2)
    cases.append({
        "name": name,
        "camera_matrix": K.tolist(),
        "distortion": d,
        "ideal_px": (ideal * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]).tolist(),
        "distorted_px": distorted.tolist(),
        "opencv_undistorted_px": undist.tolist(),
        "opencv_undistorted_default_px": undist_default.tolist(),
    })
    print(name, "max |undistortPoints default - converged| px:", np.abs(undist - undist_default).max())
out = {
    "generator": "control/tests/reference/undistort_reference.py",
    "tools": {"opencv-python-headless": cv2.__version__, "numpy": np.__version__},
    "cases": cases,
}
with open(os.path.join(HERE, "undistort_opencv.json"), "w") as f:
    json.dump(out, f, indent=1)
