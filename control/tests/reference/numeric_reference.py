#!/usr/bin/env python3
"""Reference numbers for hvs-control's tests from numpy, scipy, filterpy and Pinocchio.

- theta_u: scipy Rotation.as_rotvec of random rotations and of rotations near 0 and pi.
- ibvs_pixel: the pixel IBVS law with fx != fy and an off-centre principal point, from the
  closed-form interaction matrix of Chaumette & Hutchinson (2006) scaled by diag(fx, fy), and
  numpy.linalg.pinv, for the CURRENT, DESIRED and MEAN matrices.
- kalman: a sequence of predict/correct steps of the gripper-pose filter described in
  control/src/kalman.rs, written here with numpy and scipy rotations (full 6x6 covariances);
  and a position-only run through filterpy's KalmanFilter, which the same Rust filter must
  reproduce when the orientation stays fixed.
- hvs_law: whole hybrid-law evaluations (Eq. 33) and joint commands (Eq. 34) on the embedded
  robot, the global Jacobian from Pinocchio, the pseudo-inverse from numpy.

Run from the repository root: python3 control/tests/reference/numeric_reference.py
Writes control/tests/reference/numeric.json.
"""
import json
import math
import os

import filterpy
import numpy as np
import pinocchio as pin
import scipy
from filterpy.kalman import KalmanFilter
from scipy.spatial.transform import Rotation

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
rng = np.random.default_rng(41)


def skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


# ---------------------------------------------------------------- theta-u
theta_u = []
for r in Rotation.random(30, random_state=7):
    theta_u.append({"rotation": r.as_matrix().tolist(), "theta_u": r.as_rotvec().tolist()})
for angle in [1e-12, 1e-7, math.pi - 1e-4, math.pi - 1e-7]:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    r = Rotation.from_rotvec(axis * angle)
    theta_u.append({"rotation": r.as_matrix().tolist(), "theta_u": r.as_rotvec().tolist()})

# ---------------------------------------------------------------- pixel IBVS, fx != fy
K = dict(fx=650.0, fy=720.0, cx=600.5, cy=371.25)
SQUARE = np.array([[-0.1, 0.1, 0], [0.1, 0.1, 0], [0.1, -0.1, 0], [-0.1, -0.1, 0]])


def random_pose(t_scale, t_offset, r_scale):
    return Rotation.from_rotvec(rng.uniform(-r_scale, r_scale, 3)).as_matrix(), rng.uniform(-t_scale, t_scale, 3) + t_offset


def project(R, t):
    pc = SQUARE @ R.T + t
    u = K["fx"] * pc[:, 0] / pc[:, 2] + K["cx"]
    v = K["fy"] * pc[:, 1] / pc[:, 2] + K["cy"]
    return np.stack([u, v], 1), pc[:, 2]


def l_pixel(pix, z, k=K):
    """Chaumette & Hutchinson's point interaction matrix, scaled to pixels by diag(fx, fy)."""
    rows = []
    for (u, v), zi in zip(pix, z):
        x, y = (u - k["cx"]) / k["fx"], (v - k["cy"]) / k["fy"]
        l = np.array([[-1 / zi, 0, x / zi, x * y, -(1 + x * x), y], [0, -1 / zi, y / zi, 1 + y * y, -x * y, -x]])
        rows.append(np.diag([k["fx"], k["fy"]]) @ l)
    return np.vstack(rows)


ibvs = []
for _ in range(8):
    R, t = random_pose(0.15, np.array([0, 0, 0.9]), 0.4)
    Rd, td = random_pose(0.02, np.array([0, 0, 0.5]), 0.05)
    s, z = project(R, t)
    sd, zd = project(Rd, td)
    e = (s - sd).reshape(-1)
    lc, ld = l_pixel(s, z), l_pixel(sd, zd)
    lam = 0.2
    ibvs.append({
        "pixels": s.tolist(), "depths": z.tolist(), "desired_pixels": sd.tolist(), "desired_depths": zd.tolist(),
        "gain": lam,
        "v_current": (-lam * np.linalg.pinv(lc) @ e).tolist(),
        "v_desired": (-lam * np.linalg.pinv(ld) @ e).tolist(),
        "v_mean": (-lam * np.linalg.pinv(0.5 * (lc + ld)) @ e).tolist(),
    })

# ---------------------------------------------------------------- Kalman filter
def random_spd(scale):
    a = rng.normal(size=(6, 6))
    return (a @ a.T / 6 + np.eye(6)) * scale


p0, q_rate, r_meas = random_spd(1e-2), random_spd(1e-3), random_spd(2e-3)
pos = np.array([0.5, -2.0, 0.7])
rot = Rotation.from_rotvec([0.3, -2.9, 0.2])
true_pos, true_rot = pos.copy(), rot
P = p0.copy()
dt = 0.1
steps = []
for k in range(25):
    twist = rng.normal(size=6) * np.array([0.3, 0.3, 0.1, 0.5, 0.5, 0.8])
    # Prediction: p += v dt, R = exp(w dt) R, A = blockdiag(I, exp(w dt)), P = A P A^T + Q dt.
    step = Rotation.from_rotvec(twist[3:] * dt)
    pos = pos + twist[:3] * dt
    rot = step * rot
    A = np.eye(6)
    A[3:, 3:] = step.as_matrix()
    P = A @ P @ A.T + q_rate * dt
    # The truth moves a little differently; the camera sees it with noise.
    true_pos = true_pos + twist[:3] * dt + rng.normal(scale=0.01, size=3)
    true_rot = Rotation.from_rotvec(twist[3:] * dt + rng.normal(scale=0.01, size=3)) * true_rot
    m_pos = true_pos + rng.normal(scale=0.02, size=3)
    m_rot = Rotation.from_rotvec(rng.normal(scale=0.03, size=3)) * true_rot
    y = np.concatenate([m_pos - pos, (m_rot * rot.inv()).as_rotvec()])
    S = P + r_meas
    Kg = P @ np.linalg.inv(S)
    dx = Kg @ y
    pos = pos + dx[:3]
    rot = Rotation.from_rotvec(dx[3:]) * rot
    IK = np.eye(6) - Kg
    P = IK @ P @ IK.T + Kg @ r_meas @ Kg.T
    steps.append({
        "twist": twist.tolist(), "measured_position": m_pos.tolist(), "measured_rotation": m_rot.as_matrix().tolist(),
        "innovation": y.tolist(), "mahalanobis_squared": float(y @ np.linalg.solve(S, y)),
        "position": pos.tolist(), "rotation": rot.as_matrix().tolist(), "covariance": P.tolist(),
    })
kalman = {"dt": dt, "initial_position": [0.5, -2.0, 0.7], "initial_rotation": Rotation.from_rotvec([0.3, -2.9, 0.2]).as_matrix().tolist(),
          "initial_covariance": p0.tolist(), "process_noise_per_sec": q_rate.tolist(), "measurement_noise": r_meas.tolist(),
          "steps": steps}

# filterpy: position-only filter (F = I, B = dt I, H = I), diagonal noises.
kf = KalmanFilter(dim_x=3, dim_z=3, dim_u=3)
kf.x = np.array([0.2, 0.1, 0.6])
kf.F = np.eye(3)
kf.B = np.eye(3) * dt
kf.H = np.eye(3)
kf.P = np.eye(3) * 0.05
kf.Q = np.eye(3) * 2e-3 * dt
kf.R = np.eye(3) * 4e-4
fp_steps = []
for k in range(20):
    u = rng.normal(size=3) * 0.2
    z = kf.x + u * dt + rng.normal(scale=0.02, size=3)
    kf.predict(u=u)
    kf.update(z)
    fp_steps.append({"velocity": u.tolist(), "measured_position": z.tolist(), "position": kf.x.tolist(), "covariance": kf.P.tolist()})
filterpy_run = {"dt": dt, "initial_position": [0.2, 0.1, 0.6], "initial_variance": 0.05, "process_variance_per_sec": 2e-3,
                "measurement_variance": 4e-4, "steps": fp_steps}

# ---------------------------------------------------------------- whole HVS law on the robot
URDF = os.path.join(ROOT, "assets", "mobile_manipulator.urdf")
ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
full = pin.buildModelFromUrdf(URDF, pin.JointModelPlanar())
lock = [full.getJointId(n) for n in full.names if n not in ARM and n not in ("universe", "root_joint")]
model = pin.buildReducedModel(full, lock, pin.neutral(full))
data = model.createData()
fg, fc = model.getFrameId("gripper_tcp"), model.getFrameId("camera_optical_frame")
Kz = dict(fx=700.0, fy=700.0, cx=640.0, cy=360.0)
world_from_marker = np.eye(4)
world_from_marker[:3, :3] = np.column_stack([[1, 0, 0], [0, 0, 1], [0, -1, 0]])  # marker x = X, y = Z, z = -Y
world_from_marker[:3, 3] = [0, 0, 1.1]


def pose_of(q):
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    j = pin.getFrameJacobian(model, data, fg, pin.LOCAL_WORLD_ALIGNED)
    # Columns: the six arm joints, then the planar joint's w (omega) and local vx (v).
    return data.oMf[fg].homogeneous.copy(), data.oMf[fc].homogeneous.copy(), np.hstack([j[:, 3:9], j[:, 2:3], j[:, 0:1]])


def features(world_from_camera):
    cam_from_marker = np.linalg.inv(world_from_camera) @ world_from_marker
    pc = SQUARE @ cam_from_marker[:3, :3].T + cam_from_marker[:3, 3]
    pix = np.stack([Kz["fx"] * pc[:, 0] / pc[:, 2] + Kz["cx"], Kz["fy"] * pc[:, 1] / pc[:, 2] + Kz["cy"]], 1)
    return pix, pc[:, 2]


def lw_inv(phi):
    th = np.linalg.norm(phi)
    sk = skew(phi)
    if th < 1e-9:
        return np.eye(3) + 0.5 * sk
    return np.eye(3) + (1 - math.cos(th)) / th**2 * sk + (th - math.sin(th)) / th**3 * sk @ sk


# Goal: the scenario's grasp configuration (base at (0, -1.15, pi/2), the tool centre point on
# the bottle's axis, the camera pitched up 40 deg at the marker centre 1.1 m high);
# current: perturbed around it.
q_goal_arm = np.array([2.8827367027515476, -1.2735526433482895, 2.2321252392140316, -1.6770811057720414, 1.374039284832263, -2.9722863259131644])
hvs = []
for k in range(6):
    base_goal = np.array([0.0, -1.15, math.pi / 2])
    qg = np.concatenate([[base_goal[0], base_goal[1], math.cos(base_goal[2]), math.sin(base_goal[2])], q_goal_arm])
    g_goal, c_goal, _ = pose_of(qg)
    base = base_goal + np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.6, -0.2), rng.uniform(-0.2, 0.2)])
    q_arm = q_goal_arm + rng.uniform(-0.1, 0.1, 6)
    q = np.concatenate([[base[0], base[1], math.cos(base[2]), math.sin(base[2])], q_arm])
    g, c, J = pose_of(q)
    s, z = features(c)
    sd, zd = features(c_goal)
    e_t = g[:3, 3] - g_goal[:3, 3]
    phi = Rotation.from_matrix(g[:3, :3] @ g_goal[:3, :3].T).as_rotvec()
    e_p = np.concatenate([e_t, phi])
    lp_inv = np.eye(6)
    lp_inv[3:, 3:] = lw_inv(phi)
    camera_from_gripper = np.linalg.inv(c) @ g
    Rc = c[:3, :3]
    H = np.zeros((6, 6))
    H[:3, :3] = Rc
    H[:3, 3:] = -skew(Rc @ camera_from_gripper[:3, 3]) @ Rc
    H[3:, 3:] = Rc
    e_i = (s - sd).reshape(-1)
    kappa, lam = 0.1, 0.1
    v_g = -kappa * lp_inv @ e_p - lam * H @ np.linalg.pinv(l_pixel(s, z, Kz)) @ e_i
    cmd = np.linalg.pinv(J) @ v_g
    hvs.append({
        "base": base.tolist(), "q": q_arm.tolist(), "goal_base": base_goal.tolist(), "goal_q": q_goal_arm.tolist(),
        "world_from_marker": world_from_marker.tolist(), "pixels": s.tolist(), "depths": z.tolist(),
        "desired_pixels": sd.tolist(), "desired_depths": zd.tolist(), "kappa": kappa, "lambda": lam,
        "pose_error": e_p.tolist(), "gripper_twist": v_g.tolist(), "command": cmd.tolist(),
        "lyapunov": 0.5 * float(e_p @ e_p + e_i @ e_i),
    })

doc = {
    "generator": "control/tests/reference/numeric_reference.py",
    "tools": {"numpy": np.__version__, "scipy": scipy.__version__, "filterpy": filterpy.__version__, "pinocchio": pin.__version__},
    "intrinsics_fx_fy_cx_cy": [K["fx"], K["fy"], K["cx"], K["cy"]],
    "theta_u": theta_u, "ibvs_pixel": ibvs, "kalman": kalman, "kalman_filterpy": filterpy_run, "hvs_law": hvs,
}
with open(os.path.join(HERE, "numeric.json"), "w") as f:
    json.dump(doc, f, indent=1)
print("wrote numeric.json:", {k: len(v) for k, v in doc.items() if isinstance(v, list)})
