#!/usr/bin/env python3
"""Writes the embedded mobile manipulators: a Bulldog-like differential base, a Universal Robots
arm, a Robotiq-85-like gripper and an eye-in-hand camera.

Without an argument: the paper's robot, its arm the UR5 (assets/mobile_manipulator.urdf). With a
model name (ur3, ur3e, ur5e, ur10, ur10e, ur16e, ur20, ur30): the same robot with that arm
(assets/arms/MODEL.urdf).

Each arm follows its standard-DH table exactly: joint i's origin is
Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i) and it turns about its z axis, so the transform from
`arm_base_link` to `flange` equals the standard-DH product at every configuration.
Inertias are those of the primitive shapes used for collision, from their masses.

Run: python3 assets/tools/make_urdf.py > assets/mobile_manipulator.urdf
     for m in ur3 ur3e ur5e ur10 ur10e ur16e ur20 ur30; do
       python3 assets/tools/make_urdf.py $m > assets/arms/$m.urdf; done
"""
import math
import sys

PI2 = math.pi / 2
DEG = math.pi / 180
TWO_PI = 2 * math.pi
ALPHA = [PI2, 0.0, 0.0, PI2, -PI2, 0.0]

# The paper's UR5. Standard DH (d, a, alpha), masses [kg] of the arm base .. wrist 3 (UR5
# datasheet: 18.4 kg in all), joint speed limits (rad/s) and torques (N m).
PAPER = {
    "d": [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823],
    "a": [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0],
    "mass": [3.0, 3.2, 7.0, 2.5, 1.1, 1.1, 0.5],
    "velocity": [3.15] * 6,
    "effort": [150.0] * 3 + [28.0] * 3,
    "offsets": (0.136, 0.016),
}

# Every other model, from Universal Robots' ROS 2 description
# (github.com/UniversalRobots/Universal_Robots_ROS2_Description, commit 2221ec0f, 2024-10-14):
# config/MODEL/default_kinematics.yaml (the nominal DH: d1 = shoulder z, a2 = forearm x,
# a3 = wrist_1 x, d4 = wrist_1 z, d5 = -wrist_2 y, d6 = wrist_3 y; the same as UR's published
# "DH parameters for calculations of kinematics and dynamics"), physical_parameters.yaml (link
# masses base .. wrist 3; the shoulder and elbow offsets, where the upper arm and forearm tubes
# lie along the joint axes) and joint_limits.yaml (speed limits, torques). Every joint's position
# limit is +-360 degrees, as UR's manuals give it (UR3/UR3e's wrist 3 turns endlessly; hvs limits
# it as the others).
MODELS = {
    "ur3": {"dh": (0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819),
            "mass": [2.0, 2.0, 3.42, 1.26, 0.8, 0.8, 0.35],
            "velocity_deg": [180, 180, 180, 360, 360, 360], "effort": [56, 56, 28, 12, 12, 12],
            "offsets": (0.1198, 0.0275)},
    "ur3e": {"dh": (0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
             "mass": [2.0, 1.98, 3.4445, 1.437, 0.871, 0.805, 0.261],
             "velocity_deg": [180, 180, 180, 360, 360, 360], "effort": [54, 54, 28, 9, 9, 9],
             "offsets": (0.120, 0.027)},
    "ur5e": {"dh": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
             "mass": [4.0, 3.761, 8.058, 2.846, 1.37, 1.3, 0.365],
             "velocity_deg": [180] * 6, "effort": [150, 150, 150, 28, 28, 28],
             "offsets": (0.138, 0.007)},
    "ur10": {"dh": (0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
             "mass": [4.0, 7.1, 12.7, 4.27, 2.0, 2.0, 0.365],
             "velocity_deg": [120, 120, 180, 180, 180, 180], "effort": [330, 330, 150, 56, 56, 56],
             "offsets": (0.220941, 0.049042)},
    "ur10e": {"dh": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
              "mass": [4.0, 7.369, 13.051, 3.989, 2.1, 1.98, 0.615],
              "velocity_deg": [120, 120, 180, 180, 180, 180], "effort": [330, 330, 150, 54, 54, 54],
              "offsets": (0.1762, 0.0393)},
    "ur16e": {"dh": (0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
              "mass": [4.0, 7.369, 10.45, 4.321, 2.18, 2.033, 0.907],
              "velocity_deg": [120, 120, 180, 180, 180, 180], "effort": [330, 330, 150, 54, 54, 54],
              "offsets": (0.176, 0.040)},
    "ur20": {"dh": (0.2363, -0.862, -0.7287, 0.201, 0.1593, 0.1543),
             "mass": [4.0, 16.343, 29.632, 7.879, 3.054, 3.126, 0.926],
             "velocity_deg": [120, 120, 150, 210, 210, 210], "effort": [738, 738, 433, 107, 107, 107],
             "offsets": (0.260, 0.043)},
    "ur30": {"dh": (0.2363, -0.637, -0.5037, 0.201, 0.1593, 0.1543),
             "mass": [4.0, 16.343, 28.542, 7.156, 3.054, 3.126, 0.926],
             "velocity_deg": [120, 120, 150, 210, 210, 210], "effort": [738, 738, 433, 107, 107, 107],
             "offsets": (0.260, 0.043)},
}


def arm_of(name):
    """The arm of a model name (None: the paper's UR5)."""
    if name is None:
        return PAPER
    m = MODELS[name]
    d1, a2, a3, d4, d5, d6 = m["dh"]
    return {
        "d": [d1, 0.0, 0.0, d4, d5, d6],
        "a": [0.0, a2, a3, 0.0, 0.0, 0.0],
        "mass": m["mass"],
        "velocity": [v * DEG for v in m["velocity_deg"]],
        "effort": [float(e) for e in m["effort"]],
        "offsets": m["offsets"],
    }


def f(x):
    return repr(float(x)) if abs(x) > 1e-15 else "0"


def origin(xyz=(0, 0, 0), rpy=(0, 0, 0)):
    return f'<origin xyz="{" ".join(f(v) for v in xyz)}" rpy="{" ".join(f(v) for v in rpy)}"/>'


def cyl_inertia(m, r, l, axis):
    """Solid cylinder of radius r and length l along axis ('x', 'y' or 'z')."""
    along = 0.5 * m * r * r
    across = m * (3 * r * r + l * l) / 12.0
    d = {"x": (along, across, across), "y": (across, along, across), "z": (across, across, along)}[axis]
    return d


def box_inertia(m, sx, sy, sz):
    return (m * (sy * sy + sz * sz) / 12, m * (sx * sx + sz * sz) / 12, m * (sx * sx + sy * sy) / 12)


def sphere_inertia(m, r):
    i = 0.4 * m * r * r
    return (i, i, i)


AXIS_RPY = {"x": (0, PI2, 0), "y": (PI2, 0, 0), "z": (0, 0, 0)}


def geometry(shape):
    kind = shape[0]
    if kind == "cylinder":
        _, r, l, axis, xyz = shape
        g = f'<cylinder radius="{f(r)}" length="{f(l)}"/>'
        return origin(xyz, AXIS_RPY[axis]), g
    if kind == "box":
        _, size, xyz = shape
        return origin(xyz), f'<box size="{" ".join(f(s) for s in size)}"/>'
    if kind == "sphere":
        _, r, xyz = shape
        return origin(xyz), f'<sphere radius="{f(r)}"/>'
    raise ValueError(kind)


def inertia_of(shape, m):
    kind = shape[0]
    if kind == "cylinder":
        return cyl_inertia(m, shape[1], shape[2], shape[3]), shape[4]
    if kind == "box":
        return box_inertia(m, *shape[1]), shape[2]
    return sphere_inertia(m, shape[1]), shape[2]


def link(name, mass, shapes, color, collision=None):
    """A link whose inertia is that of its first shape (the bulk), visual = shapes,
    collision = `collision` or the shapes."""
    out = [f'  <link name="{name}">']
    if mass is not None:
        (ixx, iyy, izz), com = inertia_of(shapes[0], mass)
        out.append("    <inertial>")
        out.append(f"      {origin(com)}")
        out.append(f'      <mass value="{f(mass)}"/>')
        out.append(f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>')
        out.append("    </inertial>")
    for s in shapes:
        o, g = geometry(s)
        out.append(f'    <visual>{o}<geometry>{g}</geometry><material name="{color}"/></visual>')
    for s in collision if collision is not None else shapes:
        o, g = geometry(s)
        out.append(f"    <collision>{o}<geometry>{g}</geometry></collision>")
    out.append("  </link>")
    return "\n".join(out)


def joint(name, kind, parent, child, o, axis=None, limit=None):
    out = [f'  <joint name="{name}" type="{kind}">', f'    <parent link="{parent}"/>', f'    <child link="{child}"/>', f"    {o}"]
    if axis:
        out.append(f'    <axis xyz="{" ".join(f(v) for v in axis)}"/>')
    if limit:
        lo, hi, effort, vel = limit
        out.append(f'    <limit lower="{f(lo)}" upper="{f(hi)}" effort="{f(effort)}" velocity="{f(vel)}"/>')
    out.append("  </joint>")
    return "\n".join(out)


def main():
    model = sys.argv[1] if len(sys.argv) > 1 else None
    arm = arm_of(model)
    D, A, ARM_MASS = arm["d"], arm["a"], arm["mass"]
    generated = "assets/tools/make_urdf.py" + (f" {model}" if model else "")
    parts = ['<?xml version="1.0"?>',
             f"<!-- Generated by {generated}: edit that script, not this file. -->",
             '<robot name="hvs_mobile_manipulator">' if model is None
             else f'<robot name="hvs_mobile_manipulator_{model}">',
             '  <material name="grey"><color rgba="0.55 0.57 0.6 1"/></material>',
             '  <material name="dark"><color rgba="0.15 0.15 0.17 1"/></material>',
             '  <material name="yellow"><color rgba="0.95 0.75 0.1 1"/></material>',
             '  <material name="ur_blue"><color rgba="0.45 0.62 0.8 1"/></material>',
             '  <material name="black"><color rgba="0.05 0.05 0.05 1"/></material>']

    # --- Differential base (Bulldog-like): robot base frame on the ground at the chassis centre.
    wheel_r, track = 0.15, 0.64
    parts.append(link("base_footprint", None, [], "grey", collision=[]))
    parts.append(link("chassis_link", 60.0, [("box", (0.9, 0.6, 0.25), (0, 0, 0.25)),
                                             ("box", (0.3, 0.3, 0.025), (0.25, 0, 0.3875))], "yellow"))
    parts.append(joint("chassis_joint", "fixed", "base_footprint", "chassis_link", origin()))
    for side, y in (("left", track / 2), ("right", -track / 2)):
        parts.append(link(f"{side}_wheel_link", 3.0,
                          [("cylinder", wheel_r, 0.08, "y", (0, 0, 0))], "black",
                          collision=[("sphere", wheel_r, (0, 0, 0))]))
        parts.append(joint(f"{side}_wheel_joint", "continuous", "chassis_link", f"{side}_wheel_link",
                           origin((0, y, wheel_r)), axis=(0, 1, 0), limit=(0, 0, 60.0, 20.0)))
    # Passive casters, raised 2 mm so that the driven wheels carry the load.
    caster_r = 0.05
    for name, x in (("front", 0.36), ("rear", -0.36)):
        parts.append(link(f"{name}_caster_link", 0.5, [("sphere", caster_r, (0, 0, 0))], "dark"))
        parts.append(joint(f"{name}_caster_joint", "fixed", "chassis_link", f"{name}_caster_link",
                           origin((x, 0, caster_r + 0.002))))

    # --- The arm on the chassis top plate at (a, b, c) = (0.25, 0, 0.40) from the robot base frame.
    parts.append(link("arm_base_link", ARM_MASS[0], [("cylinder", 0.075, 0.086, "z", (0, 0, 0.043))], "grey"))
    parts.append(joint("arm_mount_joint", "fixed", "chassis_link", "arm_base_link", origin((0.25, 0, 0.40))))
    names = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
    links = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"]
    if model is None:
        shapes = [
            [("cylinder", 0.06, 0.15, "y", (0, 0, 0)), ("cylinder", 0.06, 0.09, "z", (0, 0, -0.02))],
            [("cylinder", 0.054, 0.425, "x", (-0.2125, 0, 0.136)), ("cylinder", 0.06, 0.15, "z", (0, 0, 0.08)),
             ("cylinder", 0.05, 0.14, "z", (-0.425, 0, 0.08))],
            [("cylinder", 0.04, 0.39225, "x", (-0.196125, 0, 0.016)), ("cylinder", 0.045, 0.11, "z", (-0.39225, 0, 0.06))],
            [("cylinder", 0.045, 0.11, "y", (0, 0, 0))],
            [("cylinder", 0.045, 0.11, "y", (0, 0, 0))],
            [("cylinder", 0.045, 0.03, "z", (0, 0, -0.015))],
        ]
    else:
        # The paper's UR5 shapes scaled to the model: radii with the square root of the upper
        # arm's length, the tubes where the model's offsets put them.
        k = math.sqrt(abs(A[1]) / 0.425)
        shoulder, elbow = arm["offsets"]
        a2, a3, d4 = A[1], A[2], D[3]
        r = lambda x: round(x * k, 4)
        shapes = [
            [("cylinder", r(0.06), r(0.15), "y", (0, 0, 0)), ("cylinder", r(0.06), r(0.09), "z", (0, 0, -r(0.02)))],
            [("cylinder", r(0.054), abs(a2), "x", (a2 / 2, 0, shoulder)),
             ("cylinder", r(0.06), r(0.15), "z", (0, 0, round(shoulder * 0.59, 4))),
             ("cylinder", r(0.05), r(0.14), "z", (a2, 0, round(shoulder * 0.59, 4)))],
            [("cylinder", r(0.04), abs(a3), "x", (a3 / 2, 0, elbow)),
             ("cylinder", r(0.045), max(r(0.11), round(d4 - elbow + 0.02, 4)), "z", (a3, 0, round((elbow + d4) / 2, 4)))],
            [("cylinder", r(0.045), r(0.11), "y", (0, 0, 0))],
            [("cylinder", r(0.045), r(0.11), "y", (0, 0, 0))],
            [("cylinder", r(0.045), 0.03, "z", (0, 0, -0.015))],
        ]
    colors = ["ur_blue", "grey", "grey", "ur_blue", "ur_blue", "grey"]
    parent = "arm_base_link"
    for i in range(6):
        # Joint i+1: Tx(a_i) Rx(alpha_i) of the previous row, then Tz(d_{i+1}).
        a_prev = A[i - 1] if i > 0 else 0.0
        al_prev = ALPHA[i - 1] if i > 0 else 0.0
        # Rx(al) Tz(d): translation Rx(al) * (0, 0, d).
        d = D[i]
        xyz = (a_prev, -math.sin(al_prev) * d, math.cos(al_prev) * d)
        parts.append(link(links[i], ARM_MASS[i + 1], shapes[i], colors[i]))
        parts.append(joint(f"{names[i]}_joint", "revolute", parent, links[i], origin(xyz, (al_prev, 0, 0)),
                           axis=(0, 0, 1), limit=(-TWO_PI, TWO_PI, arm["effort"][i], arm["velocity"][i])))
        parent = links[i]
    # Flange: the standard-DH frame 6 (a6 = 0, alpha6 = 0), z out of the tool face.
    parts.append(link("flange", None, [], "grey", collision=[]))
    parts.append(joint("flange_joint", "fixed", "wrist_3_link", "flange", origin()))

    # --- Gripper (Robotiq-85-like): body on the flange, two fingers sliding along flange x.
    # A short palm and long fingers: at the servo goal the gripper is pitched up 40 degrees, and a
    # longer palm's lower front edge would reach the bottle before the pads are around it.
    parts.append(link("gripper_base_link", 0.9, [("box", (0.085, 0.06, 0.06), (0, 0, 0.03))], "dark"))
    parts.append(joint("gripper_mount_joint", "fixed", "flange", "gripper_base_link", origin()))
    for side, sx in (("left", 1), ("right", -1)):
        # Pad inner face at the joint origin: x = ±(0.0425 − q); q = 0 open (85 mm), 0.0425 closed.
        parts.append(link(f"{side}_finger_link", 0.05, [("box", (0.012, 0.022, 0.12), (sx * 0.006, 0, -0.025))], "dark"))
        parts.append(joint(f"{side}_finger_joint", "prismatic", "gripper_base_link", f"{side}_finger_link",
                           origin((sx * 0.0425, 0, 0.145)), axis=(-sx, 0, 0), limit=(0.0, 0.0425, 100.0, 0.1)))
    # Tool centre point: between the finger pads, axes parallel to the flange (z = approach).
    parts.append(link("gripper_tcp", None, [], "grey", collision=[]))
    parts.append(joint("gripper_tcp_joint", "fixed", "gripper_base_link", "gripper_tcp", origin((0, 0, 0.145))))

    # --- Camera (ZED-mini-like) above the gripper; optical frame is OpenCV (x right, y down,
    # z forward) with axes parallel to the flange, 0.15 m towards flange -y ("up" in the image).
    parts.append(link("camera_link", 0.06, [("box", (0.12, 0.03, 0.03), (0, 0, 0))], "dark"))
    parts.append(joint("camera_mount_joint", "fixed", "flange", "camera_link", origin((0, -0.15, 0.045))))
    parts.append(link("camera_optical_frame", None, [], "grey", collision=[]))
    parts.append(joint("camera_optical_joint", "fixed", "camera_link", "camera_optical_frame", origin((0, 0, 0.016))))
    parts.append("</robot>")
    print("\n".join(parts))


if __name__ == "__main__":
    main()
