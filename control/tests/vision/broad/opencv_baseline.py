#!/usr/bin/env python3
"""A plain OpenCV marker detector, run on the broad set as a baseline for hvs's Rust detector.

Run from the repository root (after make_broad_set.py; see README.md):

    python3 control/tests/vision/broad/opencv_baseline.py                     # the committed 240
    python3 control/tests/vision/broad/opencv_baseline.py --set /tmp/broad600

--set DIR: the folder with ground_truth.json and images/ (default: this folder); the results go
to DIR/opencv_baseline.json (--out FILE to change) and the summary table to stdout.
--refine {subpix,lines,approx}: how the corners are refined (default subpix, see below); all
three are always measured on the same detections and compared in the JSON's "refinement"
section. --threshold {otsu,otsu+adaptive}: see step 2 (default otsu, the plain baseline).

Per image:
 1. Sensor noise, the set's recipe: n = numpy.random.default_rng(noise_seed).normal(0, noise_std,
    (height, width)); img = clip(rint(png + n), 0, 255) as uint8.
 2. Otsu threshold, inverted (cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU): dark pixels -> 255.
    With --threshold otsu+adaptive, when steps 3-4 find no marker they are repeated on
    cv2.adaptiveThreshold (ADAPTIVE_THRESH_MEAN_C, inverted, block 2 (min(w, h) // 8) + 1 px,
    C = 10 grey levels), for uneven light.
 3. cv2.findContours(RETR_CCOMP, CHAIN_APPROX_NONE); keep outer borders of dark regions (no
    parent) with area >= 12 px^2 and <= 1/4 of the frame, not touching the image border (no
    contour point within 1 px of it), whose cv2.approxPolyDP (epsilon = max(0.8, 0.04 x
    perimeter) px) has 4 vertices and is convex (cv2.isContourConvex).
 4. Layout search: every set of four of the MAX_CANDIDATES = 30 largest candidates whose areas
    are within a factor 12 of each other, whose centres (diagonal intersections) form a convex
    quadrilateral and whose smallest centre spacing is 0.25-4 times the nominal ratio
    (0.20 / 0.06) of the mean square side. A set's squares are ordered top-left, top-right,
    bottom-right, bottom-left by the angle of their centres about their mean (image y down; as
    the ground truth: valid for in-image roll within +-45 deg), each square's corners matched
    (cyclic rotation) to those predicted by the homography of the four centres, and the
    homography of all 16 corners fitted (cv2.findHomography, least squares): a coarse test on
    the unrefined corners (RMS <= max(0.15 side, 1.5 px)), then the corners are refined and the
    test repeated (RMS <= max(0.06 side, 0.8 px)), side = mean square root of the quads'
    areas. The set with the smallest RMS / side wins. (A square moved by 4 cm gives RMS / side
    of about 0.11-0.13, positives at most 0.05 with a 0.8 px floor for small, blurred squares,
    so a wrong layout with squares under about 7 px could pass. These limits were set on a set
    made with --seed 1, not on the committed seed.)
 5. Corner refinement. Chosen: subpix, which gives centre errors about 3 times smaller than
    lines and 6 times smaller than approx (median 0.05, 0.15, 0.34 px on the committed set; see
    the "refinement" section of the output); lines is better only under heavy blur:
    lines  - cv2.fitLine (DIST_HUBER) on each side's contour points (the middle 70 % of the run
             between two approxPolyDP vertices), each line moved 0.5 px outwards (contour points
             are the centres of the outermost dark pixels, the edge lies half a pixel beyond),
             corners = intersections of adjacent lines;
    subpix - cv2.cornerSubPix on the approxPolyDP vertices, half-window
             clip(round(shortest quad edge / 5), 2, 6) px,
             zeroZone (-1, -1), 40 iterations or 0.01 px;
    approx - the approxPolyDP vertices themselves.
    Centre of each square = intersection of its quad's diagonals (the projection of the square's
    centre, exact under perspective for exact corners).
 6. Pose: cv2.solvePnP(SOLVEPNP_IPPE) on the four centres (object points (+-0.10, +-0.10, 0) m),
    no distortion; also, for comparison, on the 16 corners.

Errors against the ground truth: centre error = distance (px) between detected and true centre,
per square; pose: translation error (mm) = |t - t_true|, rotation error (deg) = angle of
R R_true^T. A detection with any centre more than 5 px off counts as a gross error.

Summary (also in opencv_baseline.json): per group (all positives, each group of the set), found
rate among positives with all four squares fully inside and min_side_px >= 6; centre error median
and 95th percentile over all found squares; pose errors median / p95; negatives rejected by kind.
"""
import argparse
import itertools
import importlib.metadata
import json
import math
import os
import sys
import time

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CENTRES = np.array([(-0.10, 0.10), (0.10, 0.10), (0.10, -0.10), (-0.10, -0.10)])
SIDE = 0.06
MIN_AREA = 12.0
GROSS_PX = 5.0
MAX_CANDIDATES = 30
MAX_AREA_RATIO = 12.0
ADAPTIVE_C = 10
FINE_RMS_FRACTION = 0.06
FINE_RMS_FLOOR_PX = 0.8


def model_corners(s):
    cx, cy = CENTRES[s]
    h = SIDE / 2
    return np.array([(cx - h, cy + h), (cx + h, cy + h), (cx + h, cy - h), (cx - h, cy - h)])


MODEL16 = np.concatenate([model_corners(s) for s in range(4)])


def add_noise(img, std, seed):
    n = np.random.default_rng(seed).normal(0.0, std, size=img.shape)
    return np.clip(np.rint(img.astype(np.float64) + n), 0, 255).astype(np.uint8)


def apply_h(h, p):
    p = np.asarray(p, np.float64).reshape(-1, 2)
    q = np.column_stack([p, np.ones(len(p))]) @ h.T
    return q[:, :2] / q[:, 2:3]


def diag_intersection(c):
    """Intersection of the diagonals c0-c2 and c1-c3."""
    p, r = c[0], c[2] - c[0]
    q, s = c[1], c[3] - c[1]
    den = r[0] * s[1] - r[1] * s[0]
    if abs(den) < 1e-12:
        return None
    u = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / den
    return p + u * r


def order_by_angle_idx(pts):
    m = pts.mean(0)
    return list(np.argsort(np.arctan2(pts[:, 1] - m[1], pts[:, 0] - m[0])))


class Quad:
    def __init__(self, contour, vidx, corners):
        self.contour = contour  # Nx2 int contour points
        self.vidx = vidx  # contour indices of the 4 vertices, in corner order
        self.corners = corners  # 4x2 float, ordered by angle (clockwise on screen)
        self.area = float(cv2.contourArea(corners.astype(np.float32)))
        self.side = math.sqrt(max(self.area, 1e-9))
        self.centre = diag_intersection(corners)


def binarize(img, method):
    """Dark pixels -> 255. 'otsu': global Otsu; 'adaptive': local mean over a block of about a
    quarter of the smaller image side, minus ADAPTIVE_C grey levels."""
    if method == "otsu":
        return cv2.threshold(img, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    block = 2 * (min(img.shape) // 8) + 1
    bw = cv2.adaptiveThreshold(img, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, ADAPTIVE_C)
    return -1.0, bw


def candidates(img, method="otsu"):
    h, w = img.shape
    level, bw = binarize(img, method)
    contours, hier = cv2.findContours(bw, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    quads, at_border = [], 0
    for i, c in enumerate(contours):
        if hier[0][i][3] != -1 or len(c) < 8:
            continue
        area = cv2.contourArea(c)
        if area < MIN_AREA or area > 0.25 * w * h:
            continue
        peri = cv2.arcLength(c, True)
        approx = cv2.approxPolyDP(c, max(0.8, 0.04 * peri), True)
        if len(approx) != 4 or not cv2.isContourConvex(approx):
            continue
        pts = c[:, 0, :]
        if pts[:, 0].min() <= 1 or pts[:, 1].min() <= 1 or pts[:, 0].max() >= w - 2 or pts[:, 1].max() >= h - 2:
            at_border += 1
            continue
        ap = approx[:, 0, :]
        vidx = [int(np.flatnonzero((pts == v).all(1))[0]) for v in ap]
        order = order_by_angle_idx(ap.astype(np.float64))
        q = Quad(pts, [vidx[k] for k in order], ap[order].astype(np.float64))
        if q.centre is None:
            continue
        quads.append(q)
    return quads, at_border, float(level)


def refine_lines(q, img):
    """Corners from lines fitted to each side's contour points (see the module docstring)."""
    pts, n = q.contour.astype(np.float32), len(q.contour)
    # The contour direction (CCW or CW) relative to the corner order: walk from vertex k to k+1.
    lines = []
    centre = q.centre
    for k in range(4):
        a, b = q.vidx[k], q.vidx[(k + 1) % 4]
        # Contour run from a to b, going the way that does not pass the other vertices.
        fwd = [(a + j) % n for j in range((b - a) % n + 1)]
        others = {q.vidx[(k + 2) % 4], q.vidx[(k + 3) % 4]}
        run = fwd if not (set(fwd[1:-1]) & others) else [(a - j) % n for j in range((a - b) % n + 1)]
        m = len(run)
        drop = int(round(0.15 * m))
        sel = run[drop:m - drop] if m - 2 * drop >= 2 else run
        if len(sel) < 2:
            return None
        vx, vy, x0, y0 = cv2.fitLine(pts[sel], cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        nrm = np.array([-vy, vx], np.float64)
        p0 = np.array([x0, y0], np.float64)
        if nrm @ (p0 - centre) < 0:
            nrm = -nrm
        lines.append((p0 + 0.5 * nrm, np.array([vx, vy], np.float64)))
    out = []
    for k in range(4):
        (p, r), (q2, s) = lines[(k + 3) % 4], lines[k]
        den = r[0] * s[1] - r[1] * s[0]
        if abs(den) < 1e-9:
            return None
        u = ((q2[0] - p[0]) * s[1] - (q2[1] - p[1]) * s[0]) / den
        out.append(p + u * r)
    out = np.array(out)
    if np.abs(out - q.corners).max() > max(3.0, 0.3 * q.side):
        return None
    return out


def refine_subpix(q, img):
    shortest = min(np.linalg.norm(q.corners[(k + 1) % 4] - q.corners[k]) for k in range(4))
    win = int(np.clip(round(shortest / 5), 2, 6))
    c = q.corners.astype(np.float32).reshape(-1, 1, 2).copy()
    cv2.cornerSubPix(img, c, (win, win), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.01))
    c = c.reshape(4, 2).astype(np.float64)
    if np.abs(c - q.corners).max() > max(3.0, 0.3 * q.side):
        return None
    return c


def refine_approx(q, img):
    return q.corners.copy()


REFINERS = {"lines": refine_lines, "subpix": refine_subpix, "approx": refine_approx}


def match_corners(corners, predicted):
    """The cyclic rotation of `corners` closest to `predicted` (4x2 each)."""
    best = min(range(4), key=lambda r: np.linalg.norm(np.roll(corners, -r, 0) - predicted, axis=1).sum())
    return np.roll(corners, -best, 0), best


def layout_rms(corners16):
    h, _ = cv2.findHomography(MODEL16, corners16, 0)
    if h is None:
        return None, None
    return float(np.sqrt(np.mean(np.sum((apply_h(h, MODEL16) - corners16) ** 2, 1)))), h


def evaluate_set(set4, quads, img, refine):
    """set4: 4 quad indices. Returns (score, result dict) or None."""
    cs = np.array([quads[i].centre for i in set4])
    order = order_by_angle_idx(cs)
    idx = [set4[k] for k in order]
    cs = cs[order]
    hc = cv2.getPerspectiveTransform(CENTRES.astype(np.float32), cs.astype(np.float32))
    side = float(np.mean([quads[i].side for i in idx]))
    raw, rots = [], []
    for s, i in enumerate(idx):
        c, r = match_corners(quads[i].corners, apply_h(hc, model_corners(s)))
        raw.append(c)
        rots.append(r)
    rms0, _ = layout_rms(np.concatenate(raw))
    if rms0 is None or rms0 > max(0.15 * side, 1.5):
        return None
    refined = {}
    for name, fn in REFINERS.items():
        out = []
        for s, i in enumerate(idx):
            c = fn(quads[i], img)
            if c is None:
                out = None
                break
            out.append(np.roll(c, -rots[s], 0))
        refined[name] = out
    chosen = refined[refine]
    if chosen is None:
        return None
    c16 = np.concatenate(chosen)
    rms, _ = layout_rms(c16)
    if rms is None or rms > max(FINE_RMS_FRACTION * side, FINE_RMS_FLOOR_PX):
        return None
    return rms / side, dict(idx=idx, side=side, rms=rms, rms_raw=rms0, refined=refined)


def is_convex(p):
    d = [p[(k + 1) % 4] - p[k] for k in range(4)]
    cr = [d[k][0] * d[(k + 1) % 4][1] - d[k][1] * d[(k + 1) % 4][0] for k in range(4)]
    return all(c > 1e-9 for c in cr) or all(c < -1e-9 for c in cr)


def find_marker(quads, img, refine):
    """Tries every set of four of the (at most MAX_CANDIDATES largest) candidates."""
    quads = sorted(quads, key=lambda q: -q.area)[:MAX_CANDIDATES]
    n = len(quads)
    if n < 4:
        return None, 0, quads
    cents = np.array([q.centre for q in quads])
    areas = np.array([q.area for q in quads])
    best, tried = None, 0
    for st in itertools.combinations(range(n), 4):
        a = areas[list(st)]
        if a.max() > MAX_AREA_RATIO * a.min():
            continue
        cs = cents[list(st)]
        order = order_by_angle_idx(cs)
        if not is_convex(cs[order]):
            continue
        side = float(np.sqrt(a).mean())
        sp = min(np.linalg.norm(cs[i] - cs[j]) for i in range(4) for j in range(i + 1, 4))
        if not (0.25 * 0.2 / SIDE < sp / side < 4 * 0.2 / SIDE):
            continue
        tried += 1
        r = evaluate_set(list(st), quads, img, refine)
        if r is not None and (best is None or r[0] < best[0]):
            best = r
    return (best[1] if best else None), tried, quads


def pose_error(rvec, tvec, cam):
    cam = np.asarray(cam)
    r, _ = cv2.Rodrigues(rvec)
    dr = r @ cam[:3, :3].T
    ang = math.degrees(math.acos(np.clip((np.trace(dr) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(tvec.ravel() - cam[:3, 3]) * 1000), ang


def solve_pose(img_pts, obj_xy, k):
    kk = np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]])
    obj = np.column_stack([obj_xy, np.zeros(len(obj_xy))])
    ok, rvec, tvec = cv2.solvePnP(obj, np.asarray(img_pts, np.float64), kk, None, flags=cv2.SOLVEPNP_IPPE)
    return ok, rvec, tvec


def run_image(t, folder, refine, thresholds=("otsu",)):
    png = cv2.imread(os.path.join(folder, t["file"]), cv2.IMREAD_GRAYSCALE)
    img = add_noise(png, t["noise_std"], t["noise_seed"])
    t0 = time.perf_counter()
    for method in thresholds:
        quads_all, at_border, level = candidates(img, method)
        det, nsets, quads = find_marker(quads_all, img, refine)
        if method == thresholds[0]:
            res = {"name": t["name"], "candidates": len(quads_all), "at_border": at_border, "otsu_level": level, "sets_tried": nsets}
        if det is not None:
            break
    res["threshold_used"] = method if det is not None else None
    if det is None:
        res["found"] = False
        res["reason"] = "too few squares" if len(quads_all) < 4 else "no consistent layout"
        res["time_ms"] = 1000 * (time.perf_counter() - t0)
        return res
    chosen = det["refined"][refine]
    centres = np.array([diag_intersection(c) for c in chosen])
    ok, rvec, tvec = solve_pose(centres, CENTRES, t["intrinsics_fx_fy_cx_cy"])
    res["time_ms"] = 1000 * (time.perf_counter() - t0)
    res.update(found=True, points=centres.tolist(), corners=np.concatenate(chosen).tolist(),
               layout_rms_px=det["rms"], layout_rms_unrefined_px=det["rms_raw"], mean_side_px=det["side"])
    if t["found"]:
        gt = np.array(t["points"])
        err = np.linalg.norm(centres - gt, axis=1)
        res["centre_errors_px"] = err.tolist()
        res["gross"] = bool(err.max() > GROSS_PX)
        te, re_ = pose_error(rvec, tvec, t["camera_from_marker"])
        res["pose_t_mm"], res["pose_rot_deg"] = te, re_
        ok16, rv16, tv16 = solve_pose(np.concatenate(chosen), MODEL16, t["intrinsics_fx_fy_cx_cy"])
        res["pose16_t_mm"], res["pose16_rot_deg"] = pose_error(rv16, tv16, t["camera_from_marker"])
        # All refinements on the same detection, for the comparison.
        res["refinement"] = {}
        for name, cs in det["refined"].items():
            if cs is None:
                res["refinement"][name] = None
                continue
            cc = np.array([diag_intersection(c) for c in cs])
            res["refinement"][name] = {
                "centre_errors_px": np.linalg.norm(cc - gt, axis=1).tolist(),
                "corner_errors_px": np.linalg.norm(np.concatenate(cs) - np.array(t["corners"]), axis=1).tolist()}
    return res


def pct(x, q):
    return float(np.percentile(x, q)) if len(x) else None


def summarize(truth, results):
    by = {r["name"]: r for r in results}
    groups = ["all", "clean", "oblique", "small", "blur", "gradient", "clutter", "close"]
    out = {}
    for g in groups:
        ims = [t for t in truth if t["kind"] == "positive" and (g == "all" or g in t["groups"])]
        elig = [t for t in ims if t["fully_inside"] and t["min_side_px"] >= 6]
        found = [t for t in ims if by[t["name"]]["found"]]
        ok = [t for t in found if not by[t["name"]]["gross"]]
        errs = np.concatenate([by[t["name"]]["centre_errors_px"] for t in found]) if found else np.array([])
        te = np.array([by[t["name"]]["pose_t_mm"] for t in found])
        ra = np.array([by[t["name"]]["pose_rot_deg"] for t in found])
        rel = np.array([by[t["name"]]["pose_t_mm"] / (1000 * t["pose"]["distance_m"]) * 100 for t in found])
        te16 = np.array([by[t["name"]]["pose16_t_mm"] for t in found])
        ra16 = np.array([by[t["name"]]["pose16_rot_deg"] for t in found])
        out[g] = {
            "images": len(ims), "eligible": len(elig),
            "found_eligible": sum(by[t["name"]]["found"] for t in elig),
            "found_rate_eligible": (sum(by[t["name"]]["found"] for t in elig) / len(elig)) if elig else None,
            "found": len(found), "gross": len(found) - len(ok),
            "centre_err_px_median": pct(errs, 50), "centre_err_px_p95": pct(errs, 95), "centre_err_px_max": float(errs.max()) if len(errs) else None,
            "pose_t_mm_median": pct(te, 50), "pose_t_mm_p95": pct(te, 95),
            "pose_t_percent_of_range_median": pct(rel, 50), "pose_t_percent_of_range_p95": pct(rel, 95),
            "pose_rot_deg_median": pct(ra, 50), "pose_rot_deg_p95": pct(ra, 95),
            "pose16_t_mm_median": pct(te16, 50), "pose16_t_mm_p95": pct(te16, 95),
            "pose16_rot_deg_median": pct(ra16, 50), "pose16_rot_deg_p95": pct(ra16, 95),
        }
    neg = {}
    for t in truth:
        if t["kind"] != "negative":
            continue
        d = neg.setdefault(t["negative_kind"], {"images": 0, "rejected": 0, "false_detections": []})
        d["images"] += 1
        if by[t["name"]]["found"]:
            d["false_detections"].append(t["name"])
        else:
            d["rejected"] += 1
    ref = {}
    pos_found = [t for t in truth if t["kind"] == "positive" and by[t["name"]]["found"]]
    for name in REFINERS:
        for g in ["all", "clean", "blur", "small", "oblique"]:
            sel = [t for t in pos_found if (g == "all" or g in t["groups"]) and by[t["name"]]["refinement"][name]]
            ce = np.concatenate([by[t["name"]]["refinement"][name]["centre_errors_px"] for t in sel]) if sel else np.array([])
            co = np.concatenate([by[t["name"]]["refinement"][name]["corner_errors_px"] for t in sel]) if sel else np.array([])
            ref[f"{name}/{g}"] = {"images": len(sel), "centre_err_px_median": pct(ce, 50), "centre_err_px_p95": pct(ce, 95),
                                  "corner_err_px_median": pct(co, 50), "corner_err_px_p95": pct(co, 95)}
    return out, neg, ref


def fmt(x, f="{:.3f}"):
    return "-" if x is None else f.format(x)


def rounded(x, nd=4):
    if isinstance(x, float):
        return round(x, nd)
    if isinstance(x, dict):
        return {k: rounded(v, nd) for k, v in x.items()}
    if isinstance(x, list):
        return [rounded(v, nd) for v in x]
    return x


def dump_json(doc, path, list_key="images"):
    """JSON with the top level indented and one line per entry of doc[list_key]; floats
    rounded to 1e-4."""
    doc = rounded(doc)
    head = {k: v for k, v in doc.items() if k != list_key}
    text = json.dumps(head, indent=1)[:-2]
    items = ",\n  ".join(json.dumps(x) for x in doc[list_key])
    with open(path, "w") as f:
        f.write(text + ',\n "' + list_key + '": [\n  ' + items + "\n ]\n}\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--set", default=HERE)
    ap.add_argument("--out", default=None)
    ap.add_argument("--threshold", default="otsu", choices=["otsu", "otsu+adaptive"],
                    help="otsu (the plain baseline) or otsu+adaptive (local mean when Otsu finds no marker)")
    ap.add_argument("--refine", default="subpix", choices=list(REFINERS))
    args = ap.parse_args()
    with open(os.path.join(args.set, "ground_truth.json")) as f:
        gt = json.load(f)
    truth = gt["images"]
    results = []
    for t in truth:
        results.append(run_image(t, args.set, args.refine, args.threshold.split("+")))
    groups, neg, ref = summarize(truth, results)
    misses = [r["name"] for r, t in zip(results, truth) if t["found"] and not r["found"]]
    times = [r["time_ms"] for r in results]
    # Keep the file small: per image, the centres but not the corners, and floats to 1e-4.
    for r in results:
        r.pop("corners", None)
        r.pop("time_ms", None)
        for v in (r.get("refinement") or {}).values():
            if v:
                v.pop("corner_errors_px", None)
    tools = {"opencv-python-headless": importlib.metadata.version("opencv-python-headless"),
             "cv2.__version__": cv2.__version__, "numpy": np.__version__, "python": sys.version.split()[0]}
    doc = {"generator": "control/tests/vision/broad/opencv_baseline.py",
           "command": " ".join(["python3", "control/tests/vision/broad/opencv_baseline.py"] + sys.argv[1:]),
           "ground_truth": {"generator": gt["generator"], "seed": gt["seed"], "count": gt["count"]},
           "tools": tools, "threshold": args.threshold, "refine": args.refine, "pose": "solvePnP IPPE on the 4 centres (pose16_*: on the 16 corners)",
           "summary": groups, "negatives": neg, "refinement": ref, "missed_positives": misses, "images": results}
    out = args.out or os.path.join(args.set, "opencv_baseline.json")
    dump_json(doc, out)

    print(f"set {args.set}: {len(truth)} images, threshold={args.threshold}, refine={args.refine}, OpenCV {cv2.__version__}")
    print(f"{'group':9} {'n':>4} {'elig':>4} {'found':>6} {'rate':>6} {'gross':>5} {'ctr med':>8} {'ctr p95':>8} {'ctr max':>8} "
          f"{'t mm med':>8} {'t mm p95':>8} {'t% p95':>6} {'rot med':>7} {'rot p95':>7}")
    for g, s in groups.items():
        print(f"{g:9} {s['images']:4d} {s['eligible']:4d} {s['found_eligible']:6d} {fmt(s['found_rate_eligible'], '{:.3f}'):>6} {s['gross']:5d} "
              f"{fmt(s['centre_err_px_median']):>8} {fmt(s['centre_err_px_p95']):>8} {fmt(s['centre_err_px_max']):>8} "
              f"{fmt(s['pose_t_mm_median'], '{:.2f}'):>8} {fmt(s['pose_t_mm_p95'], '{:.2f}'):>8} {fmt(s['pose_t_percent_of_range_p95'], '{:.2f}'):>6} "
              f"{fmt(s['pose_rot_deg_median'], '{:.2f}'):>7} {fmt(s['pose_rot_deg_p95'], '{:.2f}'):>7}")
    print("negatives rejected: " + ", ".join(f"{k} {v['rejected']}/{v['images']}" for k, v in neg.items())
          + f"; total {sum(v['rejected'] for v in neg.values())}/{sum(v['images'] for v in neg.values())}")
    fps = [n for v in neg.values() for n in v["false_detections"]]
    if fps:
        print("false detections: " + ", ".join(fps))
    print("refinement (centre px med/p95, corner px med/p95): " + "; ".join(
        f"{k} {fmt(v['centre_err_px_median'])}/{fmt(v['centre_err_px_p95'])} {fmt(v['corner_err_px_median'])}/{fmt(v['corner_err_px_p95'])}"
        for k, v in ref.items()))
    print(f"missed positives ({len(misses)}): " + ", ".join(misses))
    print(f"time per image (detection and pose, after loading and noise): median {np.median(times):.1f} ms, max {np.max(times):.1f} ms")


if __name__ == "__main__":
    main()
