#!/usr/bin/env python3
"""Reference data for hvs-control's hand-eye calibration: OpenCV's cv2.calibrateHandEye (Tsai,
Park, Daniilidis) on synthetic eye-in-hand data.

Three cases: exact poses, poses with noise on the camera's view of the target (0.5 mm, 0.1 deg
per pose, as a planar pose from a marker), and noise on both the target's view and the arm's
kinematics. Each case stores the inputs (base_from_gripper and camera_from_target as 4x4), the
true gripper_from_camera, and OpenCV's answer for each method.

Run from the repository root (OpenCV from PyPI):
    python3 -m venv /tmp/venv-vision && /tmp/venv-vision/bin/pip install opencv-python-headless numpy
    /tmp/venv-vision/bin/python control/tests/reference/hand_eye_reference.py
"""
import json
import os

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
rng = np.random.default_rng(42)


def pose(rvec, t):
    m = np.eye(4)
    m[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float))[0]
    m[:3, 3] = t
    return m


def inv(m):
    r = m[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ m[:3, 3]
    return out


def noisy(m, trans_std, rot_std_deg):
    d = pose(rng.normal(0, np.radians(rot_std_deg), 3), rng.normal(0, trans_std, 3))
    return m @ d


# The camera on the flange: 0.15 m off the gripper, turned (the project's URDF is close to this).
x_true = pose([0.05, -0.03, 0.02], [0.012, -0.149, -0.084])
base_from_target = pose([1.2, -1.2, 1.2], [0.9, 0.1, 0.7])

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


def make_case(name, n, view_noise, arm_noise):
    gripper = []
    views = []
    for i in range(n):
        # The camera 0.6 m in front of the target (its z towards the viewer), facing it (turned
        # about x by pi), tilted by up to 0.5 rad about each axis.
        base_from_camera = (
            base_from_target
            @ pose(rng.uniform(-0.5, 0.5, 3), [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.6])
            @ pose([np.pi, 0, 0], [0, 0, 0])
        )
        base_from_gripper = base_from_camera @ inv(x_true)
        camera_from_target = inv(base_from_camera) @ base_from_target
        if view_noise:
            camera_from_target = noisy(camera_from_target, *view_noise)
        if arm_noise:
            base_from_gripper = noisy(base_from_gripper, *arm_noise)
        gripper.append(base_from_gripper)
        views.append(camera_from_target)
    results = {}
    for m, flag in METHODS.items():
        r, t = cv2.calibrateHandEye(
            [g[:3, :3] for g in gripper], [g[:3, 3] for g in gripper],
            [v[:3, :3] for v in views], [v[:3, 3] for v in views], method=flag)
        out = np.eye(4)
        out[:3, :3] = r
        out[:3, 3] = t.ravel()
        results[m] = out.tolist()
    return {
        "name": name,
        "view_noise_m_deg": view_noise,
        "arm_noise_m_deg": arm_noise,
        "base_from_gripper": [g.tolist() for g in gripper],
        "camera_from_target": [v.tolist() for v in views],
        "true_gripper_from_camera": x_true.tolist(),
        "opencv_gripper_from_camera": results,
    }


cases = [
    make_case("exact", 10, None, None),
    make_case("view_noise", 15, (0.0005, 0.1), None),
    make_case("view_and_arm_noise", 15, (0.0005, 0.1), (0.0003, 0.05)),
]
out = {
    "generator": "control/tests/reference/hand_eye_reference.py",
    "tools": {"opencv-python-headless": cv2.__version__, "numpy": np.__version__},
    "convention": "calibrateHandEye(R/t_gripper2base = base_from_gripper, R/t_target2cam = camera_from_target) -> R/t_cam2gripper = gripper_from_camera",
    "cases": cases,
}
with open(os.path.join(HERE, "hand_eye_opencv.json"), "w") as f:
    json.dump(out, f, indent=1)
for c in cases:
    for m, x in c["opencv_gripper_from_camera"].items():
        x = np.array(x)
        dt = np.linalg.norm(x[:3, 3] - x_true[:3, 3]) * 1e3
        dr = np.degrees(np.linalg.norm(cv2.Rodrigues(x[:3, :3] @ x_true[:3, :3].T)[0]))
        print(f"{c['name']:>20} {m:>11}: {dt:.4f} mm, {dr:.4f} deg from the truth")
