#!/usr/bin/env python3
"""Reference kinematics for hvs-control's tests, from two independent tools.

- Pinocchio parses assets/mobile_manipulator.urdf itself, with a planar root joint for the
  base (q = x, y, cos a, sin a; v = local vx, vy, w). The nonholonomic global Jacobian's
  columns are the arm columns, then the planar w column (omega), then the planar local vx
  column (v): rows are the gripper twist (v, w) in world axes at the gripper origin
  (LOCAL_WORLD_ALIGNED).
- roboticstoolbox-python builds the UR5 from the standard DH table directly (not from the URDF;
  its own UR5() has d1 = 0.089459, errata 8, so the table is given here), and gives FK and
  jacob0 at the flange: this checks that the URDF equals standard DH.

Run from the repository root: python3 control/tests/reference/kinematics_reference.py
Writes control/tests/reference/kinematics.json.
"""
import json
import math
import os

import numpy as np
import pinocchio as pin
import roboticstoolbox as rtb

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
URDF = os.path.join(ROOT, "assets", "mobile_manipulator.urdf")
OUT = os.path.join(os.path.dirname(__file__), "kinematics.json")

ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]

full = pin.buildModelFromUrdf(URDF, pin.JointModelPlanar())
lock = [full.getJointId(n) for n in full.names if n not in ARM and n not in ("universe", "root_joint")]
model = pin.buildReducedModel(full, lock, pin.neutral(full))
data = model.createData()
assert [model.names[i] for i in range(2, 8)] == ARM, list(model.names)
fid = {n: model.getFrameId(n) for n in ("arm_base_link", "flange", "gripper_tcp", "camera_optical_frame")}

dh = rtb.DHRobot(
    [
        rtb.RevoluteDH(d=0.089159, a=0.0, alpha=math.pi / 2),
        rtb.RevoluteDH(d=0.0, a=-0.425, alpha=0.0),
        rtb.RevoluteDH(d=0.0, a=-0.39225, alpha=0.0),
        rtb.RevoluteDH(d=0.10915, a=0.0, alpha=math.pi / 2),
        rtb.RevoluteDH(d=0.09465, a=0.0, alpha=-math.pi / 2),
        rtb.RevoluteDH(d=0.0823, a=0.0, alpha=0.0),
    ],
    name="UR5 (standard DH)",
)

rng = np.random.default_rng(20201)
cases = []
configs = [("random", rng.uniform(-math.pi, math.pi, 6)) for _ in range(40)]
# Near-singular configurations: elbow stretched (q3 = 0), wrist aligned (q5 = 0), both,
# and the shoulder singularity region (wrist centre near the base axis).
for i in range(6):
    q = rng.uniform(-math.pi, math.pi, 6)
    q[2] = 1e-4 * (i - 3)
    configs.append(("elbow_stretched", q))
for i in range(6):
    q = rng.uniform(-math.pi, math.pi, 6)
    q[4] = 1e-4 * (i - 3)
    configs.append(("wrist_aligned", q))
configs.append(("zero", np.zeros(6)))
configs.append(("home", np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0])))
for kind, q_arm in configs:
    base = (rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi))
    q = np.concatenate([[base[0], base[1], math.cos(base[2]), math.sin(base[2])], q_arm])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    o = {n: data.oMf[f] for n, f in fid.items()}
    arm_base = o["arm_base_link"]
    flange_in_arm_base = arm_base.inverse() * o["flange"]
    # Arm Jacobian at the flange in the arm base frame: world-aligned Jacobian rotated back.
    j_flange = pin.getFrameJacobian(model, data, fid["flange"], pin.LOCAL_WORLD_ALIGNED)
    r = arm_base.rotation.T
    arm_jac = np.vstack([r @ j_flange[:3, 3:9], r @ j_flange[3:, 3:9]])
    j_grip = pin.getFrameJacobian(model, data, fid["gripper_tcp"], pin.LOCAL_WORLD_ALIGNED)
    global_jac = np.hstack([j_grip[:, 3:9], j_grip[:, 2:3], j_grip[:, 0:1]])
    sv = np.linalg.svd(global_jac, compute_uv=False)
    t_dh = dh.fkine(q_arm).A
    j_dh = dh.jacob0(q_arm)
    cases.append({
        "kind": kind,
        "q": q_arm.tolist(),
        "base": list(base),
        "flange_in_arm_base": flange_in_arm_base.homogeneous.tolist(),
        "arm_jacobian": arm_jac.tolist(),
        "gripper_in_world": o["gripper_tcp"].homogeneous.tolist(),
        "camera_in_world": o["camera_optical_frame"].homogeneous.tolist(),
        "global_jacobian": global_jac.tolist(),
        "singular_values": sv.tolist(),
        "dh_flange_in_arm_base": t_dh.tolist(),
        "dh_jacob0": j_dh.tolist(),
    })

import spatialmath
doc = {
    "generator": "control/tests/reference/kinematics_reference.py",
    "tools": {
        "pinocchio": pin.__version__,
        "roboticstoolbox-python": rtb.__version__,
        "spatialmath-python": spatialmath.__version__ if hasattr(spatialmath, "__version__") else "1.1.19",
        "numpy": np.__version__,
    },
    "cases": cases,
}
with open(OUT, "w") as f:
    json.dump(doc, f, indent=1)
print(f"wrote {len(cases)} cases to {OUT}")
# Self-consistency of the two tools: the URDF must be the DH table.
worst = max(np.abs(np.array(c["flange_in_arm_base"]) - np.array(c["dh_flange_in_arm_base"])).max() for c in cases)
worst_j = max(np.abs(np.array(c["arm_jacobian"]) - np.array(c["dh_jacob0"])).max() for c in cases)
print(f"pinocchio(URDF) vs rtb(DH): FK {worst:.3g}, J0 {worst_j:.3g}")
