#!/usr/bin/env python3
"""Synthetic marker images with exact ground truth, made with OpenCV, for hvs-control's tests.

Each image is OpenCV's warpPerspective of a texture of the default marker (0.40 m board, four
0.06 m squares at (+-0.10, +-0.10) m) into a 4x supersampled frame, composited over a
background, blurred by a Gaussian of 0.5 supersampled pixels (a lens-like point spread), then
area-averaged (cv2.INTER_AREA) to the camera's size, so each pixel integrates its footprint like
a sensor. The texture has about one texel per supersampled pixel at the board, with the square
edges on texel boundaries: a much finer texture is point-sampled by INTER_LINEAR, and every
supersampled pixel comes out fully dark or fully light, which quantizes the edges to 1/8 px. The pixel convention is
OpenCV's: pixel (0, 0) is the centre of the top-left pixel, u = fx X/Z + cx.

Ground truth (ground_truth.json): intrinsics, camera_from_marker, the exact projections of the
four square centres and the 16 corners (marker order), and whether the marker should be found.
pnp_opencv.json: cv2.solvePnP (ITERATIVE) and cv2.solvePnPGeneric (IPPE, both solutions with
their reprojection errors) on the ground-truth centres plus fixed noise.

Run from the repository root: python3 control/tests/vision/make_images.py
"""
import json
import math
import os

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "images")
SS = 4  # supersampling factor
BOARD = 0.40
SIDE = 0.06
CENTRES = [(-0.10, 0.10), (0.10, 0.10), (0.10, -0.10), (-0.10, -0.10)]
rng = np.random.default_rng(5)


def texture(texel, squares=True):
    """The board with `texel` m per texel; `BOARD / texel` is a multiple of 40 so that the
    square edges (multiples of 0.01 m from the board edge) fall on texel boundaries."""
    n = int(round(BOARD / texel))
    tex = np.full((n, n), 235, np.uint8)
    if squares:
        for cx, cy in CENTRES:
            # Texel (a, b) centre is at X = (a + 0.5) res - 0.2, Y = 0.2 - (b + 0.5) res.
            a0 = int(round((cx - SIDE / 2 + BOARD / 2) / texel))
            a1 = int(round((cx + SIDE / 2 + BOARD / 2) / texel))
            b0 = int(round((BOARD / 2 - (cy + SIDE / 2)) / texel))
            b1 = int(round((BOARD / 2 - (cy - SIDE / 2)) / texel))
            tex[b0:b1, a0:a1] = 18
    return tex


def look_at(distance, yaw_deg, pitch_deg, roll_deg, target=(0.0, 0.0)):
    """camera_from_marker for a camera `distance` from the board centre, seen from yaw/pitch."""
    yaw, pitch, roll = map(math.radians, (yaw_deg, pitch_deg, roll_deg))
    c = distance * np.array([math.sin(yaw) * math.cos(pitch), math.sin(pitch), math.cos(yaw) * math.cos(pitch)])
    z = np.array([target[0], target[1], 0.0]) - c
    z /= np.linalg.norm(z)
    down = np.array([0.0, -1.0, 0.0])
    x = np.cross(down, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.stack([x, y, z])  # rows: camera axes in marker coordinates
    cr, sr = math.cos(roll), math.sin(roll)
    r = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]]) @ r
    t = -r @ c
    return r, t


def project(k, r, t, pts):
    p = np.array([[x, y, 0.0] for x, y in pts]) @ r.T + t
    return np.stack([k[0] * p[:, 0] / p[:, 2] + k[2], k[1] * p[:, 1] / p[:, 2] + k[3]], 1)


def corners_of(cx, cy):
    h = SIDE / 2
    return [(cx - h, cy + h), (cx + h, cy + h), (cx + h, cy - h), (cx - h, cy - h)]


def render(case):
    w, h = case["size"]
    k = case["k"]
    r, t = look_at(*case["view"])
    # About one texel per supersampled pixel where the board is.
    footprint = np.linalg.norm(t) / k[0] / SS
    n = 40 * max(1, int(round(BOARD / footprint / 40)))
    texel = BOARD / n
    tex = texture(texel, case.get("squares", True))
    kk = np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]])
    a_ss = np.array([[SS, 0, (SS - 1) / 2], [0, SS, (SS - 1) / 2], [0, 0, 1.0]])  # u_ss = SS (u + 0.5) - 0.5
    m_tex = np.array([[texel, 0, 0.5 * texel - BOARD / 2], [0, -texel, BOARD / 2 - 0.5 * texel], [0, 0, 1.0]])
    hom = a_ss @ kk @ np.column_stack([r[:, 0], r[:, 1], t]) @ m_tex
    size = (w * SS, h * SS)
    warped = cv2.warpPerspective(tex, hom, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    mask = cv2.warpPerspective(np.full(tex.shape, 255, np.uint8), hom, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    bg = np.full((h * SS, w * SS), case.get("background", 120), np.uint8)
    for _ in range(case.get("clutter", 0)):
        # Dark quadrilaterals and blobs in the background.
        cx, cy = rng.uniform(0, w * SS), rng.uniform(0, h * SS)
        s = rng.uniform(20, 90) * SS
        pts = np.array([[cx + s * math.cos(a) * rng.uniform(0.6, 1.0), cy + s * math.sin(a) * rng.uniform(0.6, 1.0)]
                        for a in np.sort(rng.uniform(0, 2 * math.pi, 4))], np.int32)
        cv2.fillPoly(bg, [pts], int(rng.uniform(10, 60)))
    m = mask.astype(np.float64) / 255.0
    img = m * warped + (1 - m) * bg
    for occ in case.get("occlude", []):
        # A grey patch over square `occ` (in the supersampled frame).
        c = project(k, r, t, [CENTRES[occ]])[0]
        cv2.circle(img, (int(SS * (c[0] + 0.5)), int(SS * (c[1] + 0.5))), int(SS * case.get("occlude_px", 60)), 150, -1)
    img = cv2.GaussianBlur(img, (0, 0), 0.5)
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    if "gradient" in case:
        lo, hi = case["gradient"]
        ramp = np.linspace(lo, hi, w)[None, :] * np.linspace(1.0, 0.85, h)[:, None]
        img = img * ramp
    if "blur" in case:
        img = cv2.GaussianBlur(img, (0, 0), case["blur"])
    if "noise" in case:
        img = img + rng.normal(0, case["noise"], img.shape)
    img = np.clip(np.round(img), 0, 255).astype(np.uint8)
    cv2.imwrite(os.path.join(OUT, case["name"] + ".png"), img)
    centres = project(k, r, t, CENTRES)
    corners = np.concatenate([project(k, r, t, corners_of(*c)) for c in CENTRES])
    cam_from_marker = np.eye(4)
    cam_from_marker[:3, :3], cam_from_marker[:3, 3] = r, t
    return {
        "name": case["name"], "file": case["name"] + ".png", "kind": case["kind"], "found": case["found"],
        "width": w, "height": h, "intrinsics_fx_fy_cx_cy": k, "distance_m": case["view"][0],
        "camera_from_marker": cam_from_marker.tolist(), "points": centres.tolist(), "corners": corners.tolist(),
    }


K0 = [700.0, 700.0, 640.0, 360.0]
K1 = [650.0, 720.0, 600.5, 371.25]
S0 = (1280, 720)
cases = [
    # Clean views: distance, yaw, pitch, roll (degrees), target offset on the board.
    dict(name="clean_goal_0.40m_frontal", view=(0.40, 0, 0, 0), kind="clean"),
    dict(name="clean_0.35m_frontal", view=(0.35, 0, 0, 0), kind="clean"),
    dict(name="clean_0.6m_tilted", view=(0.6, 20, -15, 5), kind="clean"),
    dict(name="clean_1.0m_frontal", view=(1.0, 0, 0, 0, (0.05, -0.03)), kind="clean"),
    dict(name="clean_1.0m_yaw30", view=(1.0, 30, 5, -8), kind="clean"),
    dict(name="clean_1.0m_pitch25_roll15", view=(1.0, -10, 25, 15), kind="clean"),
    dict(name="clean_2.0m_yaw40", view=(2.0, 40, 10, 0), kind="clean"),
    dict(name="clean_3.0m", view=(3.0, -25, 5, 3), kind="clean"),
    dict(name="clean_3.5m", view=(3.5, 15, 0, -5), kind="clean"),
    dict(name="clean_odd_intrinsics_1.2m", view=(1.2, 20, -10, 10), kind="clean", k=K1, size=(1281, 719)),
    # Hard: noise, blur, uneven light, clutter.
    dict(name="hard_noise_1.0m", view=(1.0, 15, 5, 5), kind="hard", noise=6.0),
    dict(name="hard_blur_1.5m", view=(1.5, -20, 0, 0), kind="hard", blur=1.5),
    dict(name="hard_gradient_0.8m", view=(0.8, 10, -10, 0), kind="hard", gradient=(0.45, 1.1)),
    dict(name="hard_clutter_1.2m", view=(1.2, -15, 5, -10), kind="hard", clutter=14, noise=2.0),
    dict(name="hard_all_2.0m", view=(2.0, 25, 10, 5), kind="hard", noise=4.0, blur=1.0, gradient=(0.6, 1.05), clutter=8),
    dict(name="hard_goal_noise_0.40m", view=(0.40, 2, -1, 1), kind="hard", noise=4.0, blur=0.8),
    # Negatives: the marker is not (fully) there.
    dict(name="neg_square_cut_by_border", view=(0.45, 0, 0, 0, (-0.24, 0.0)), kind="negative", found=False),
    dict(name="neg_square_out_of_frame", view=(0.45, 0, 0, 0, (-0.42, 0.0)), kind="negative", found=False),
    dict(name="neg_square_occluded", view=(1.0, 10, 0, 0), kind="negative", found=False, occlude=[2], occlude_px=40),
    dict(name="neg_blank_board", view=(1.0, 0, 0, 0), kind="negative", found=False, squares=False),
    dict(name="neg_clutter_no_marker", view=(9.0, 0, 60, 0), kind="negative", found=False, squares=False, clutter=25),
]
os.makedirs(OUT, exist_ok=True)
truth = []
for c in cases:
    c.setdefault("k", K0)
    c.setdefault("size", S0)
    c.setdefault("found", True)
    truth.append(render(c))
    print(c["name"])

# OpenCV's planar pose on the ground-truth centres plus fixed noise.
obj = np.array([[x, y, 0.0] for x, y in CENTRES])
pnp = []
for t in truth:
    if not t["found"]:
        continue
    k = t["intrinsics_fx_fy_cx_cy"]
    kk = np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]])
    img = np.array(t["points"]) + rng.normal(0, 0.15, (4, 2))
    ok, rvec, tvec = cv2.solvePnP(obj, img, kk, None, flags=cv2.SOLVEPNP_ITERATIVE)
    n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, kk, None, flags=cv2.SOLVEPNP_IPPE)
    ippe = []
    for i in range(n):
        rm, _ = cv2.Rodrigues(rvecs[i])
        ippe.append({"rotation": rm.tolist(), "translation": tvecs[i].ravel().tolist(), "rms_px": float(np.ravel(errs)[i])})
    rm, _ = cv2.Rodrigues(rvec)
    pnp.append({"name": t["name"], "intrinsics_fx_fy_cx_cy": k, "image_points": img.tolist(),
                "iterative": {"ok": bool(ok), "rotation": rm.tolist(), "translation": tvec.ravel().tolist()},
                "ippe": ippe})

tools = {"opencv-python-headless": cv2.__version__, "numpy": np.__version__}
with open(os.path.join(HERE, "ground_truth.json"), "w") as f:
    json.dump({"generator": "control/tests/vision/make_images.py", "tools": tools, "object_centres": CENTRES,
               "square_side": SIDE, "images": truth}, f, indent=1)
with open(os.path.join(HERE, "pnp_opencv.json"), "w") as f:
    json.dump({"generator": "control/tests/vision/make_images.py", "tools": tools, "object_points": obj.tolist(), "cases": pnp}, f, indent=1)
