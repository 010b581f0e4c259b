#!/usr/bin/env python3
"""A broad, randomly drawn set of synthetic marker images with exact ground truth.

Run from the repository root (numpy and opencv-python-headless from PyPI, see README.md):

    python3 control/tests/vision/broad/make_broad_set.py                      # 240 images, committed
    python3 control/tests/vision/broad/make_broad_set.py --count 600 --out /tmp/broad600

Options: --count N (default 240), --seed S (default 20240611), --out DIR (default: this folder;
the PNGs go to DIR/images/, the ground truth to DIR/ground_truth.json). The set is fully
deterministic: image i is drawn from numpy's default_rng([seed, i]) alone, and its kind (positive
or negative, which camera) depends on i alone, so a set of 240 is exactly the first 240 images
of the set of 600 with the same seed.

The marker (the same as control/tests/vision/make_images.py): a 0.40 m white board (grey 235)
with four black (grey 18) squares of side 0.06 m centred at (-0.10, 0.10), (0.10, 0.10),
(0.10, -0.10), (-0.10, -0.10) m in the marker frame (x right, y up on the board, z out of the
board towards the camera). Squares are listed in that order (top-left, top-right, bottom-right,
bottom-left) and each square's corners top-left, top-right, bottom-right, bottom-left in the
marker frame. The squares are identical, so the order is the "upright" one: the generator only
keeps poses where sorting the projected centres by their angle about their mean (image y down,
atan2 ascending from -180 deg) gives the marker order with at least 10 deg to spare, i.e. the
in-image roll of the layout stays well inside +-45 deg.

Rendering (as in make_images.py): the board texture (about one texel per supersampled pixel at
the nearest square corner, square edges on texel boundaries) is warped by cv2.warpPerspective
(INTER_LINEAR) into a frame supersampled SS = 4 times, over a uniform background (grey 60-190)
with optional clutter drawn on the background first (so clutter is always behind the board,
never over it); an occluding patch, for that negative, is drawn over the board. The frame is then
blurred in the supersampled domain by a Gaussian of sigma_ss = sqrt(0.5^2 + (4 sigma)^2)
supersampled pixels, where 0.5 is the lens-like base spread of make_images.py and sigma (0-2) is
the drawn blur in final pixels; then area-averaged (cv2.INTER_AREA) to the camera's size. Then a
multiplicative linear lighting gradient: factor(u, v) = 1 + a s(u, v), with
s = ((u - (w-1)/2) cos(theta) + (v - (h-1)/2) sin(theta)) / R, R the largest value of the
numerator over the four frame corners (so s runs from -1 to 1 across the frame), amplitude
a in [0, 0.6] (the "+-60 %") and direction theta; then a clip to [0, 255] and a gamma
255 (I / 255)^gamma, gamma in [0.6, 1.7]; then rounding to 8 bits. Pixel convention: OpenCV's,
pixel (0, 0) is the centre of the top-left pixel, u = fx X/Z + cx, and supersampled pixel
u_ss = SS (u + 0.5) - 0.5.

Sensor noise is NOT in the PNGs (to keep the repository small): each image records noise_std
and an integer noise_seed, and whoever reads the image adds the noise. The reference recipe
(used by opencv_baseline.py; other implementations need only follow it closely, not bit for bit):

    n = numpy.random.default_rng(noise_seed).normal(0.0, noise_std, size=(height, width))
    noisy = numpy.clip(numpy.rint(png.astype(float64) + n), 0, 255).astype(uint8)

Poses: distance from the camera to the board centre in [0.35, 3.5] m, log-uniform for half the
draws and uniform for the other half (so that both close and small views are common; square_out
negatives: log-uniform in [0.35, 1.5] m, and aim offsets up to +-1.3); yaw and pitch
(camera position seen from the board, as make_images.py's look_at) uniform in +-50 deg, roll
+-25 deg; then the camera is turned (smallest rotation) so that the board centre lands at
pixel (cx + ax w/2, cy + ay h/2) with ax, ay uniform in +-0.6 (halved on each retry when the
squares do not fit, so close views end up nearly centred). A pose is redrawn when any square
corner or board corner is less than 2 cm in front of the camera, when (positives) any square
corner is within 4 px of the image border, or when the upright order above is not clear.
camera_from_marker = [[R, t], [0, 0, 0, 1]] maps marker coordinates to camera coordinates
(x right, y down, z forward).

Cameras: even i 1280x720, fx = fy = 700, cx = 640, cy = 360; odd i 640x480, fx = fy = 500,
cx = 320, cy = 240; no distortion.

Degradations, drawn independently per image. With probability 0.2 an image is "mild" (no blur,
no gradient, no clutter, noise 0-2, gamma 0.8-1.25, yaw and pitch within +-25 deg), so that the
clean group is not tiny; otherwise: blur sigma ~ U(0, 2) px with probability 0.4 (else 0),
gradient amplitude ~ U(0, 0.6) with probability 0.4 (else 0), clutter (6-25 random dark or light
rectangles, squares and lines of random size and angle) with probability 0.3, noise_std ~ U(0, 8)
with probability 0.5 (else U(0, 2)), gamma ~ U(0.6, 1.7).

Negatives (found: false), images with i % 20 in (5, 14), i.e. 10 %; the k-th negative (k = 0, 1,
...) has kind NEGATIVE_KINDS[(k // 2) % 6], so each kind comes with both cameras:
  square_out      - one or more squares cut by the image border (less than 75 % of its area inside)
                    or out of the frame, with at least two squares fully inside;
  occluded        - one square fully covered by a grey or white patch (a disc of radius
                    5-7.5 cm or a square of half side 4.5-6 cm at a random angle, in the board
                    plane, grey 150-250, never over another square);
  blank_board     - the board without squares;
  clutter_only    - clutter (20-45 items), no board at all;
  three_squares   - one square missing;
  wrong_layout    - one square moved by 4 cm along the board's x or y axis.
For negatives "points" and "corners" are those of the nominal marker at that pose (what would be
seen were it complete); `negative` says what was changed.

Ground truth (DIR/ground_truth.json), per image: name, file, kind ("positive"/"negative"),
negative_kind, groups, found, width, height, intrinsics_fx_fy_cx_cy, pose (distance_m, yaw_deg,
pitch_deg, roll_deg, aim_offset [ax, ay]), camera_from_marker, points (exact projections of the
four square centres, not centroids), corners (16, squares in order, corners in order),
noise_std, noise_seed, blur_sigma_px, gamma, gradient {amplitude, direction_deg}, clutter (number
of items, 0 for none), background (grey), profile ("mild"/"random"), min_side_px (min over the
four squares of the shortest edge of its projected quadrilateral), fully_inside (all 16 corners
inside the image area [-0.5, w-0.5] x [-0.5, h-0.5]), order_margin_deg, negative (details).

Groups (an image may be in several): oblique (max(|yaw|, |pitch|) >= 30 deg), small
(min_side_px < 12), blur (blur_sigma_px >= 1), gradient (amplitude >= 0.3), clutter (clutter > 0),
close (distance < 0.7 m), clean (none of those and noise_std <= 2).
"""
import argparse
import importlib.metadata
import json
import math
import os
import sys

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SS = 4
BOARD = 0.40
SIDE = 0.06
WHITE, BLACK = 235, 18
CENTRES = [(-0.10, 0.10), (0.10, 0.10), (0.10, -0.10), (-0.10, -0.10)]
CAMERAS = [((1280, 720), [700.0, 700.0, 640.0, 360.0]), ((640, 480), [500.0, 500.0, 320.0, 240.0])]
NEGATIVE_KINDS = ["square_out", "occluded", "blank_board", "clutter_only", "three_squares", "wrong_layout"]
POSITIVE_MARGIN_PX = 4.0
MIN_DEPTH = 0.02
ORDER_MARGIN_DEG = 10.0
MAX_TEXELS = 6000


def corners_of(cx, cy):
    """Square corners, top-left, top-right, bottom-right, bottom-left (marker y up)."""
    h = SIDE / 2
    return [(cx - h, cy + h), (cx + h, cy + h), (cx + h, cy - h), (cx - h, cy - h)]


def texture(texel, centres):
    """The board with `texel` m per texel and squares at `centres`; BOARD / texel is a multiple of
    40 so that square edges (multiples of 0.01 m from the board edge) fall on texel boundaries.
    Texel (a, b) has its centre at X = (a + 0.5) texel - 0.2, Y = 0.2 - (b + 0.5) texel."""
    n = int(round(BOARD / texel))
    tex = np.full((n, n), WHITE, np.uint8)
    for cx, cy in centres:
        a0 = int(round((cx - SIDE / 2 + BOARD / 2) / texel))
        a1 = int(round((cx + SIDE / 2 + BOARD / 2) / texel))
        b0 = int(round((BOARD / 2 - (cy + SIDE / 2)) / texel))
        b1 = int(round((BOARD / 2 - (cy - SIDE / 2)) / texel))
        tex[b0:b1, a0:a1] = BLACK
    return tex


def look_at(distance, yaw_deg, pitch_deg, roll_deg):
    """camera_from_marker (R, t) as make_images.py's look_at with target (0, 0)."""
    yaw, pitch, roll = map(math.radians, (yaw_deg, pitch_deg, roll_deg))
    c = distance * np.array([math.sin(yaw) * math.cos(pitch), math.sin(pitch), math.cos(yaw) * math.cos(pitch)])
    z = -c / np.linalg.norm(c)
    down = np.array([0.0, -1.0, 0.0])
    x = np.cross(down, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.stack([x, y, z])
    cr, sr = math.cos(roll), math.sin(roll)
    r = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]]) @ r
    return r, -r @ c


def turn_towards(r, t, k, u, v):
    """Turns the camera (smallest rotation about its centre) so that the marker origin, now on the
    optical axis, projects to pixel (u, v)."""
    d = np.array([(u - k[2]) / k[0], (v - k[3]) / k[1], 1.0])
    d /= np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return r, t
    angle = math.atan2(s, float(z @ d))
    rot, _ = cv2.Rodrigues(axis / s * angle)
    return rot @ r, rot @ t


def camera_points(r, t, pts):
    return np.array([[x, y, 0.0] for x, y in pts]) @ r.T + t


def project(k, r, t, pts):
    p = camera_points(r, t, pts)
    return np.stack([k[0] * p[:, 0] / p[:, 2] + k[2], k[1] * p[:, 1] / p[:, 2] + k[3]], 1)


def board_corners():
    b = BOARD / 2
    return [(-b, b), (b, b), (b, -b), (-b, -b)]


def all_square_corners(centres=CENTRES):
    return [c for cc in centres for c in corners_of(*cc)]


def inside_fraction(quad, w, h):
    """Fraction of the area of the convex quad (4x2, px) inside the image area."""
    frame = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], np.float32)
    q = np.asarray(quad, np.float32)
    if cv2.contourArea(q, oriented=True) < 0:
        q = q[::-1].copy()
    area = cv2.contourArea(q)
    inter, _ = cv2.intersectConvexConvex(q, frame)
    return float(min(1.0, inter / area)) if area > 0 else 0.0


def order_margin(centres_px):
    """How far (deg) the upright order is from breaking: sorting by atan2 about the mean must give
    0, 1, 2, 3, and the margin is the smallest angle of centre 0 (top-left) or 3 (bottom-left)
    from the 'seam' at +-180 deg. Negative when the order is wrong."""
    m = centres_px.mean(0)
    ang = np.degrees(np.arctan2(centres_px[:, 1] - m[1], centres_px[:, 0] - m[0]))
    if list(np.argsort(ang)) != [0, 1, 2, 3]:
        return -1.0
    return float(min(ang[0] + 180.0, 180.0 - ang[3]))


def min_side(corners16):
    c = np.asarray(corners16).reshape(4, 4, 2)
    return float(min(np.linalg.norm(q[(j + 1) % 4] - q[j]) for q in c for j in range(4)))


def draw_pose(rng, k, size, mild, want):
    """Draws a pose. want: 'inside' (all squares well inside the frame) or 'cut' (for the
    square_out negative). Returns (pose dict, r, t, extra)."""
    w, h = size
    for _ in range(10000):
        if want == "cut":
            dist = math.exp(rng.uniform(math.log(0.35), math.log(1.5)))
        elif rng.uniform() < 0.5:
            dist = math.exp(rng.uniform(math.log(0.35), math.log(3.5)))
        else:
            dist = rng.uniform(0.35, 3.5)
        lim = 25.0 if mild else 50.0
        yaw, pitch = rng.uniform(-lim, lim), rng.uniform(-lim, lim)
        roll = rng.uniform(-25.0, 25.0)
        r0, t0 = look_at(dist, yaw, pitch, roll)
        scale = 1.3 if want == "cut" else 0.6
        ax, ay = rng.uniform(-scale, scale), rng.uniform(-scale, scale)
        for _attempt in range(4):
            r, t = turn_towards(r0, t0, k, k[2] + ax * w / 2, k[3] + ay * h / 2)
            depths = np.concatenate([camera_points(r, t, all_square_corners())[:, 2],
                                     camera_points(r, t, board_corners())[:, 2]])
            if depths.min() < MIN_DEPTH:
                break
            corners = project(k, r, t, all_square_corners())
            centres = project(k, r, t, CENTRES)
            margin = order_margin(centres)
            pose = dict(distance_m=dist, yaw_deg=yaw, pitch_deg=pitch, roll_deg=roll, aim_offset=[ax, ay])
            if want == "inside":
                m = POSITIVE_MARGIN_PX - 0.5
                ok = (corners[:, 0].min() >= m and corners[:, 0].max() <= w - 1 - m
                      and corners[:, 1].min() >= m and corners[:, 1].max() <= h - 1 - m)
                if ok and margin >= ORDER_MARGIN_DEG:
                    return pose, r, t, margin
                if margin < ORDER_MARGIN_DEG:
                    break
                ax, ay = ax / 2, ay / 2
            else:
                fr = [inside_fraction(corners[4 * s:4 * s + 4], w, h) for s in range(4)]
                full = sum(f >= 1.0 - 1e-9 for f in fr)
                if min(fr) < 0.75 and full >= 2 and margin >= ORDER_MARGIN_DEG:
                    return pose, r, t, (margin, fr)
                break
    raise RuntimeError("no pose found")


def draw_clutter(rng, bg, w, h, count):
    """Random dark or light rectangles (some square, of the markers' sizes) and lines on the
    supersampled background `bg` (uint8, in place)."""
    for _ in range(count):
        grey = int(rng.uniform(0, 70)) if rng.uniform() < 0.6 else int(rng.uniform(170, 255))
        cx, cy = rng.uniform(-0.1 * w, 1.1 * w), rng.uniform(-0.1 * h, 1.1 * h)
        ang = rng.uniform(0, math.pi)
        if rng.uniform() < 0.7:
            a = math.exp(rng.uniform(math.log(5), math.log(160)))
            b = a if rng.uniform() < 0.4 else a * rng.uniform(0.2, 1.0)
            ca, sa = math.cos(ang), math.sin(ang)
            pts = [(cx + ca * x - sa * y, cy + sa * x + ca * y) for x, y in
                   [(-a / 2, -b / 2), (a / 2, -b / 2), (a / 2, b / 2), (-a / 2, b / 2)]]
            p = np.array([[(SS * (u + 0.5) - 0.5) * 16, (SS * (v + 0.5) - 0.5) * 16] for u, v in pts])
            cv2.fillPoly(bg, [np.round(p).astype(np.int32)], grey, lineType=cv2.LINE_8, shift=4)
        else:
            length = rng.uniform(30, 400)
            thick = max(1, int(round(SS * rng.uniform(1, 6))))
            p0 = (cx - 0.5 * length * math.cos(ang), cy - 0.5 * length * math.sin(ang))
            p1 = (cx + 0.5 * length * math.cos(ang), cy + 0.5 * length * math.sin(ang))
            q0 = tuple(int(round((SS * (c + 0.5) - 0.5) * 16)) for c in p0)
            q1 = tuple(int(round((SS * (c + 0.5) - 0.5) * 16)) for c in p1)
            cv2.line(bg, q0, q1, grey, thick, lineType=cv2.LINE_8, shift=4)


def render(size, k, r, t, centres_drawn, board, background, clutter, rng, patch, blur, grad, gamma):
    w, h = size
    kk = np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]])
    a_ss = np.array([[SS, 0, (SS - 1) / 2], [0, SS, (SS - 1) / 2], [0, 0, 1.0]])
    bg = np.full((h * SS, w * SS), background, np.uint8)
    if clutter:
        draw_clutter(rng, bg, w, h, clutter)
    if board:
        zmin = camera_points(r, t, all_square_corners())[:, 2].min()
        footprint = zmin / k[0] / SS
        n = min(MAX_TEXELS, 40 * max(1, int(round(BOARD / footprint / 40))))
        texel = BOARD / n
        tex = texture(texel, centres_drawn)
        m_tex = np.array([[texel, 0, 0.5 * texel - BOARD / 2], [0, -texel, BOARD / 2 - 0.5 * texel], [0, 0, 1.0]])
        hom = a_ss @ kk @ np.column_stack([r[:, 0], r[:, 1], t]) @ m_tex
        cv2.warpPerspective(tex, hom, (w * SS, h * SS), dst=bg, flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_TRANSPARENT)
    if patch is not None:
        poly, grey = patch
        p = project(k, r, t, poly)
        p = (SS * (p + 0.5) - 0.5) * 16
        cv2.fillPoly(bg, [np.round(p).astype(np.int32)], grey, lineType=cv2.LINE_8, shift=4)
    img = bg.astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), math.sqrt(0.5 ** 2 + (SS * blur) ** 2))
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA).astype(np.float64)
    amp, theta = grad
    if amp > 0:
        uu, vv = np.meshgrid(np.arange(w) - (w - 1) / 2, np.arange(h) - (h - 1) / 2)
        c, s = math.cos(math.radians(theta)), math.sin(math.radians(theta))
        num = uu * c + vv * s
        rad = max(abs((w - 1) / 2 * c) + abs((h - 1) / 2 * s), 1e-9)
        img = img * (1.0 + amp * num / rad)
    img = np.clip(img, 0, 255)
    img = 255.0 * (img / 255.0) ** gamma
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def make_image(seed, i):
    rng = np.random.default_rng([seed, i])
    size, k = CAMERAS[i % 2]
    w, h = size
    negative = i % 20 in (5, 14)
    neg_kind = None
    if negative:
        nk = 2 * (i // 20) + (1 if i % 20 == 14 else 0)
        neg_kind = NEGATIVE_KINDS[(nk // 2) % len(NEGATIVE_KINDS)]
    mild = (not negative) and rng.uniform() < 0.2
    if mild:
        blur, amp, clutter, noise, gamma = 0.0, 0.0, 0, rng.uniform(0, 2), rng.uniform(0.8, 1.25)
    else:
        blur = rng.uniform(0, 2) if rng.uniform() < 0.4 else 0.0
        amp = rng.uniform(0, 0.6) if rng.uniform() < 0.4 else 0.0
        clutter = int(rng.integers(6, 26)) if rng.uniform() < 0.3 else 0
        noise = rng.uniform(0, 8) if rng.uniform() < 0.5 else rng.uniform(0, 2)
        gamma = rng.uniform(0.6, 1.7)
    theta = rng.uniform(0, 360)
    background = int(rng.integers(60, 191))
    noise_seed = int(rng.integers(0, 2 ** 31 - 1))

    pose, r, t, extra = draw_pose(rng, k, size, mild, "cut" if neg_kind == "square_out" else "inside")
    details = {}
    centres_drawn = list(CENTRES)
    board, patch = True, None
    if neg_kind == "square_out":
        margin, fr = extra
        details = {"inside_fraction": fr, "cut_squares": [s for s in range(4) if fr[s] < 1.0 - 1e-9]}
    else:
        margin = extra
    if neg_kind == "occluded":
        s = int(rng.integers(0, 4))
        cx, cy = CENTRES[s]
        grey = int(rng.integers(150, 251))
        if rng.uniform() < 0.5:
            rad = rng.uniform(0.05, 0.075)
            poly = [(cx + rad * math.cos(a), cy + rad * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 96, endpoint=False)]
            shape = "disc"
        else:
            half = rng.uniform(0.045, 0.06)  # inscribed radius > the square's half diagonal (0.0424)
            ang = rng.uniform(0, math.pi / 2)
            poly = [(cx + half * (math.cos(ang) * x - math.sin(ang) * y), cy + half * (math.sin(ang) * x + math.cos(ang) * y))
                    for x, y in [(-1, -1), (1, -1), (1, 1), (-1, 1)]]
            shape = "square"
        patch = (poly, grey)
        details = {"occluded_square": s, "patch": shape, "patch_grey": grey}
    elif neg_kind == "blank_board":
        centres_drawn = []
    elif neg_kind == "clutter_only":
        board = False
        clutter = int(rng.integers(20, 46))
    elif neg_kind == "three_squares":
        s = int(rng.integers(0, 4))
        centres_drawn = [c for j, c in enumerate(CENTRES) if j != s]
        details = {"missing_square": s}
    elif neg_kind == "wrong_layout":
        s = int(rng.integers(0, 4))
        dx, dy = [(0.04, 0.0), (-0.04, 0.0), (0.0, 0.04), (0.0, -0.04)][int(rng.integers(0, 4))]
        centres_drawn[s] = (CENTRES[s][0] + dx, CENTRES[s][1] + dy)
        details = {"moved_square": s, "moved_by_m": [dx, dy], "drawn_centres": [list(c) for c in centres_drawn]}

    img = render(size, k, r, t, centres_drawn, board, background, clutter, rng, patch, blur, (amp, theta), gamma)
    points = project(k, r, t, CENTRES)
    corners = project(k, r, t, all_square_corners())
    fully_inside = bool(corners[:, 0].min() >= -0.5 and corners[:, 0].max() <= w - 0.5
                        and corners[:, 1].min() >= -0.5 and corners[:, 1].max() <= h - 0.5)
    ms = min_side(corners)
    groups = []
    if max(abs(pose["yaw_deg"]), abs(pose["pitch_deg"])) >= 30:
        groups.append("oblique")
    if ms < 12:
        groups.append("small")
    if blur >= 1:
        groups.append("blur")
    if amp >= 0.3:
        groups.append("gradient")
    if clutter > 0:
        groups.append("clutter")
    if pose["distance_m"] < 0.7:
        groups.append("close")
    if not groups and noise <= 2:
        groups.append("clean")
    name = f"b{i:04d}_{neg_kind if negative else 'pos'}"
    cam = np.eye(4)
    cam[:3, :3], cam[:3, 3] = r, t
    truth = {
        "name": name, "file": "images/" + name + ".png", "kind": "negative" if negative else "positive",
        "negative_kind": neg_kind, "groups": groups, "found": not negative, "width": w, "height": h,
        "intrinsics_fx_fy_cx_cy": k, "pose": pose, "camera_from_marker": cam.tolist(),
        "points": points.tolist(), "corners": corners.tolist(),
        "noise_std": noise, "noise_seed": noise_seed, "blur_sigma_px": blur, "gamma": gamma,
        "gradient": {"amplitude": amp, "direction_deg": theta}, "clutter": clutter, "background": background,
        "profile": "mild" if mild else "random", "min_side_px": ms, "fully_inside": fully_inside,
        "order_margin_deg": margin, "negative": details,
    }
    return img, truth


def dump_json(doc, path, list_key="images"):
    """JSON with the top level indented and one line per entry of doc[list_key]."""
    head = {k: v for k, v in doc.items() if k != list_key}
    text = json.dumps(head, indent=1)[:-2]
    items = ",\n  ".join(json.dumps(x) for x in doc[list_key])
    with open(path, "w") as f:
        f.write(text + ',\n "' + list_key + '": [\n  ' + items + "\n ]\n}\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=240)
    ap.add_argument("--seed", type=int, default=20240611)
    ap.add_argument("--out", default=HERE)
    args = ap.parse_args()
    os.makedirs(os.path.join(args.out, "images"), exist_ok=True)
    truth = []
    for i in range(args.count):
        img, t = make_image(args.seed, i)
        cv2.imwrite(os.path.join(args.out, t["file"]), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        truth.append(t)
        if i % 20 == 0:
            print(f"{i}/{args.count} {t['name']}", file=sys.stderr, flush=True)
    tools = {"opencv-python-headless": importlib.metadata.version("opencv-python-headless"),
             "cv2.__version__": cv2.__version__, "numpy": np.__version__, "python": sys.version.split()[0]}
    doc = {
        "generator": "control/tests/vision/broad/make_broad_set.py",
        "command": " ".join(["python3", "control/tests/vision/broad/make_broad_set.py"] + sys.argv[1:]),
        "seed": args.seed, "count": args.count, "tools": tools,
        "board_size": BOARD, "square_side": SIDE, "object_centres": CENTRES, "board_grey": WHITE, "square_grey": BLACK,
        "conventions": "pixel (0,0) is the centre of the top-left pixel; u = fx X/Z + cx; camera x right, y down, z forward; "
                       "marker x right, y up, z out of the board; squares TL, TR, BR, BL; corners TL, TR, BR, BL (marker frame)",
        "noise_recipe": "n = numpy.random.default_rng(noise_seed).normal(0.0, noise_std, size=(height, width)); "
                        "noisy = numpy.clip(numpy.rint(png.astype(float64) + n), 0, 255).astype(uint8)",
        "groups": {"oblique": "max(|yaw|,|pitch|) >= 30 deg", "small": "min_side_px < 12", "blur": "blur_sigma_px >= 1",
                   "gradient": "gradient amplitude >= 0.3", "clutter": "clutter > 0", "close": "distance < 0.7 m",
                   "clean": "none of the above and noise_std <= 2"},
        "images": truth,
    }
    dump_json(doc, os.path.join(args.out, "ground_truth.json"))
    n_neg = sum(t["kind"] == "negative" for t in truth)
    counts = {}
    for t in truth:
        for g in t["groups"]:
            counts[g] = counts.get(g, 0) + 1
    print(f"{args.count} images ({n_neg} negatives) in {args.out}; groups: {counts}")


if __name__ == "__main__":
    main()
