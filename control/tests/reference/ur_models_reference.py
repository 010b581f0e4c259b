#!/usr/bin/env python3
"""Reference kinematics and limits of every Universal Robots arm hvs embeds, from tools and data
nobody here wrote.

- The DH tables and limits below are typed from Universal Robots' ROS 2 description
  (github.com/UniversalRobots/Universal_Robots_ROS2_Description, commit 2221ec0f of 2024-10-14:
  config/MODEL/default_kinematics.yaml, joint_limits.yaml). With UR_DESCRIPTION=PATH (a checkout
  of it), every number is checked against those files first.
- roboticstoolbox-python evaluates each DH table (standard DH, alpha = pi/2, 0, 0, pi/2, -pi/2,
  0): flange FK and jacob0 in the arm base frame.
- Pinocchio parses hvs's embedded URDF of the model (assets/arms/MODEL.urdf, the paper's
  assets/mobile_manipulator.urdf for the UR5) itself: the same FK, and the joint speed limits and
  torques as it reads them. The script fails unless Pinocchio's FK of the URDF equals
  roboticstoolbox's of the table (1e-12).

Run from the repository root: python3 control/tests/reference/ur_models_reference.py
Writes control/tests/reference/ur_models.json.
"""
import json
import math
import os

import numpy as np
import pinocchio as pin
import roboticstoolbox as rtb

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
OUT = os.path.join(os.path.dirname(__file__), "ur_models.json")
ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]

# d1, a2, a3, d4, d5, d6 (m); joint speed limits (degrees/s); torques (N m).
UR = {
    "ur3": ((0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819), (180, 180, 180, 360, 360, 360), (56, 56, 28, 12, 12, 12)),
    "ur3e": ((0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921), (180, 180, 180, 360, 360, 360), (54, 54, 28, 9, 9, 9)),
    "ur5": ((0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823), (180,) * 6, (150, 150, 150, 28, 28, 28)),
    "ur5e": ((0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996), (180,) * 6, (150, 150, 150, 28, 28, 28)),
    "ur10": ((0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922), (120, 120, 180, 180, 180, 180), (330, 330, 150, 56, 56, 56)),
    "ur10e": ((0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655), (120, 120, 180, 180, 180, 180), (330, 330, 150, 54, 54, 54)),
    "ur16e": ((0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655), (120, 120, 180, 180, 180, 180), (330, 330, 150, 54, 54, 54)),
    "ur20": ((0.2363, -0.862, -0.7287, 0.201, 0.1593, 0.1543), (120, 120, 150, 210, 210, 210), (738, 738, 433, 107, 107, 107)),
    "ur30": ((0.2363, -0.637, -0.5037, 0.201, 0.1593, 0.1543), (120, 120, 150, 210, 210, 210), (738, 738, 433, 107, 107, 107)),
}


def check_against_description(path):
    import yaml

    for name, (dh, vel, eff) in UR.items():
        k = yaml.safe_load(open(os.path.join(path, "config", name, "default_kinematics.yaml")))["kinematics"]
        got = (k["shoulder"]["z"], k["forearm"]["x"], k["wrist_1"]["x"], k["wrist_1"]["z"], -k["wrist_2"]["y"], k["wrist_3"]["y"])
        assert np.allclose(got, dh, atol=1e-12), (name, got, dh)
        text = open(os.path.join(path, "config", name, "joint_limits.yaml")).read().replace("!degrees", "")
        lim = yaml.safe_load(text)["joint_limits"]
        assert [lim[j]["max_velocity"] for j in ARM] == list(vel), name
        assert [lim[j]["max_effort"] for j in ARM] == list(eff), name
    print("every table equals Universal Robots' description")


def dh_robot(dh):
    d1, a2, a3, d4, d5, d6 = dh
    p = math.pi / 2
    return rtb.DHRobot([
        rtb.RevoluteDH(d=d1, a=0.0, alpha=p),
        rtb.RevoluteDH(d=0.0, a=a2, alpha=0.0),
        rtb.RevoluteDH(d=0.0, a=a3, alpha=0.0),
        rtb.RevoluteDH(d=d4, a=0.0, alpha=p),
        rtb.RevoluteDH(d=d5, a=0.0, alpha=-p),
        rtb.RevoluteDH(d=d6, a=0.0, alpha=0.0),
    ])


def main():
    if os.environ.get("UR_DESCRIPTION"):
        check_against_description(os.environ["UR_DESCRIPTION"])
    rng = np.random.default_rng(2026)
    out = {"tools": {"pinocchio": pin.__version__, "roboticstoolbox": rtb.__version__, "numpy": np.__version__}, "models": {}}
    worst = 0.0
    for name, (dh, vel_deg, effort) in UR.items():
        urdf = os.path.join(ROOT, "assets", "mobile_manipulator.urdf" if name == "ur5" else f"arms/{name}.urdf")
        model = pin.buildModelFromUrdf(urdf)
        lock = [model.getJointId(n) for n in model.names if n not in ARM and n != "universe"]
        arm = pin.buildReducedModel(model, lock, pin.neutral(model))
        data = arm.createData()
        assert [arm.names[i] for i in range(1, 7)] == ARM, list(arm.names)
        base, flange = arm.getFrameId("arm_base_link"), arm.getFrameId("flange")
        robot = dh_robot(dh)
        cases = []
        qs = [np.zeros(6), np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0])]
        qs += [rng.uniform(-math.pi, math.pi, 6) for _ in range(12)]
        for q in qs:
            pin.forwardKinematics(arm, data, q)
            pin.updateFramePlacements(arm, data)
            t_urdf = (data.oMf[base].inverse() * data.oMf[flange]).homogeneous
            t_dh = robot.fkine(q).A
            worst = max(worst, float(np.abs(t_urdf - t_dh).max()))
            assert np.abs(t_urdf - t_dh).max() < 1e-12, (name, q, t_urdf, t_dh)
            cases.append({"q": q.tolist(), "arm_base_from_flange": t_dh.tolist(), "jacobian": robot.jacob0(q).tolist()})
        out["models"][name] = {
            "urdf": os.path.relpath(urdf, ROOT),
            "dh": {"d1": dh[0], "a2": dh[1], "a3": dh[2], "d4": dh[3], "d5": dh[4], "d6": dh[5]},
            # The paper's UR5 keeps its own 3.15 rad/s (the URDF the paper's results were made with).
            "velocity_limits": [float(arm.velocityLimit[i]) for i in range(6)],
            "velocity_limits_published": [v * math.pi / 180 for v in vel_deg],
            "effort_limits": [float(arm.effortLimit[i]) for i in range(6)],
            "position_limits": [[float(arm.lowerPositionLimit[i]), float(arm.upperPositionLimit[i])] for i in range(6)],
            "cases": cases,
        }
    out["urdf_vs_dh_max_abs"] = worst
    with open(OUT, "w") as f:
        json.dump(out, f)
    print(f"wrote {OUT}: {len(UR)} models, URDF (Pinocchio) vs DH (roboticstoolbox) within {worst:.1e}")


if __name__ == "__main__":
    main()
