"""Inspection metrics against the ground truth (pure functions).

Reconstruction (the paper's Table III): for each reconstructed crack point, the shortest distance
to the ground-truth crack outline — the real gaps' boundary on the top face, z_S = 0, so height
errors count — summarised as mean, SD and max in mm; and *coverage*: the share of ground-truth
centreline length within 0.5 mm of some reconstructed point, so that no method scores well by
reconstructing little.

Edges: a planned edge is *real* when most of its pixels lie within ``EDGE_MATCH_M`` (on the part,
in camera pixels) of a real crack's pixels in the ground-truth masks drawn with the true camera
pose, *fake* when they lie nearer a painted fake's, otherwise *spurious* (vision saw something
that is neither).
"""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree

from drake_crack.motion.touch_log import NO_CONTACT
from drake_crack.station.gelsight import GELSIGHT

COVERAGE_TOLERANCE_M = 0.0005
CENTRELINE_STEP_M = 0.0001
EDGE_MATCH_M = 0.003


def to_structure_frame(points_W: np.ndarray, X_WS: RigidTransform) -> np.ndarray:
    points_W = np.asarray(points_W, float).reshape(-1, 3)
    return X_WS.inverse().multiply(points_W.T).T if len(points_W) else points_W


def outline_segments(gt: dict) -> np.ndarray:
    """(M, 2, 2) segments of every ring of the real gap regions, in the structure frame."""
    segments = []
    for region in gt["gap_regions"]:
        for ring in [region["exterior"], *region["interiors"]]:
            ring = np.asarray(ring, float)
            segments.append(np.stack([ring[:-1], ring[1:]], axis=1))
    return np.concatenate(segments) if segments else np.zeros((0, 2, 2))


def distances_to_outline(points_S: np.ndarray, segments: np.ndarray,
                         chunk: int = 4096) -> np.ndarray:
    """3-D distance from points to the outline lying in the plane z_S = 0."""
    points_S = np.asarray(points_S, float).reshape(-1, 3)
    if len(points_S) == 0 or len(segments) == 0:
        return np.full(len(points_S), np.nan)
    a, b = segments[:, 0], segments[:, 1]
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-18)
    out = np.empty(len(points_S))
    for start in range(0, len(points_S), chunk):
        p = points_S[start:start + chunk, :2]
        t = np.clip(((p[:, None, :] - a[None]) * d[None]).sum(axis=2) / dd[None], 0, 1)
        closest = a[None] + t[..., None] * d[None]
        planar = np.sqrt(((p[:, None, :] - closest) ** 2).sum(axis=2)).min(axis=1)
        out[start:start + chunk] = np.hypot(planar, points_S[start:start + chunk, 2])
    return out


def sample_polyline(points: np.ndarray, step: float = CENTRELINE_STEP_M) -> np.ndarray:
    points = np.asarray(points, float)
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(out)


def ideal_touches(gt: dict, spacing_m: float) -> int:
    """The touches an ideal plan needs (issue 20's yardstick): over the true cracks and the
    painted fakes, ⌈length / spacing⌉ + 1 each (both ends and the spacing rule between)."""
    total = 0
    for record in gt["real_cracks"] + gt["fakes"]:
        line = np.asarray(record["centreline_m"], float)
        length = float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum())
        total += int(np.ceil(length / spacing_m)) + 1
    return total


def coverage(points_S: np.ndarray, gt: dict, tolerance_m: float = COVERAGE_TOLERANCE_M) -> float:
    """Share of the real cracks' centreline length within ``tolerance_m`` (3-D) of a point."""
    samples = [sample_polyline(c["centreline_m"]) for c in gt["real_cracks"]]
    if not samples:
        return 1.0
    samples = np.concatenate(samples)
    samples = np.column_stack([samples, np.zeros(len(samples))])
    if len(points_S) == 0:
        return 0.0
    distance, _ = cKDTree(np.asarray(points_S, float)).query(samples)
    return float((distance <= tolerance_m).mean())


def reconstruction_scores(points_W: np.ndarray, gt: dict, X_WS: RigidTransform) -> dict:
    """How far reconstructed crack points lie from the true crack outline: their number, the
    mean, standard deviation and largest distance (mm; None without points)."""
    points_S = to_structure_frame(points_W, X_WS)
    if len(points_S) == 0:
        return {"points": 0, "mean_mm": None, "sd_mm": None, "max_mm": None}
    d = distances_to_outline(points_S, outline_segments(gt)) * 1e3
    return {"points": int(len(points_S)), "mean_mm": round(float(np.mean(d)), 4),
            "sd_mm": round(float(np.std(d)), 4), "max_mm": round(float(np.max(d)), 4)}


def label_edges(edge_pixels: dict[int, np.ndarray], real: np.ndarray, fake: np.ndarray,
                match_px: float) -> dict[int, str]:
    """``real`` / ``fake`` / ``spurious`` for each planned edge by its (row, col) pixels against
    the ground-truth masks in the camera image (``real``, ``fake``: drawn with the *true* camera
    pose, as detection is scored): real when its pixels lie (median) within ``match_px`` of a
    real crack's pixels and nearer them than a fake's, fake the other way round, else spurious.
    In the image, not through the believed camera pose in the world: a hand-eye error moves the
    plan's world points off the marks the camera saw, not its pixels."""
    def distance(mask: np.ndarray) -> np.ndarray | None:
        mask = np.asarray(mask, bool)
        if not mask.any():
            return None
        return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)

    d_real_px, d_fake_px = distance(real), distance(fake)
    labels = {}
    for edge, pixels in edge_pixels.items():
        rows, cols = np.asarray(pixels, int).T
        d_real = np.median(d_real_px[rows, cols]) if d_real_px is not None else np.inf
        d_fake = np.median(d_fake_px[rows, cols]) if d_fake_px is not None else np.inf
        if min(d_real, d_fake) > match_px:
            labels[edge] = "spurious"
        else:
            labels[edge] = "real" if d_real <= d_fake else "fake"
    return labels


def edge_match_px(K: np.ndarray, X_CS: RigidTransform, match_m: float = EDGE_MATCH_M) -> float:
    """``match_m`` on the structure's top face in camera pixels: at the face's centre's depth
    (``X_CS``: the structure in the true camera frame), along the focal length."""
    return match_m * float(K[0, 0]) / float(X_CS.translation()[2])


def edge_counts(labels: dict[int, str], rejected: set[int]) -> dict:
    real = [e for e, k in labels.items() if k == "real"]
    fake = [e for e, k in labels.items() if k == "fake"]
    spurious = [e for e, k in labels.items() if k == "spurious"]
    return {"real_total": len(real), "real_kept": sum(1 for e in real if e not in rejected),
            "fake_total": len(fake), "fake_rejected": sum(1 for e in fake if e in rejected),
            "spurious_total": len(spurious),
            "spurious_rejected": sum(1 for e in spurious if e in rejected)}


def press_summary(records) -> dict:
    """How the touches' presses went. Of the touches whose press latched and whose frame was
    taken: the share whose *first* press's frame showed contact, how many stayed empty
    (``no_contact``); over all touches, how many were pressed more than once; and the true press
    force at the captures (simulation only: ``None`` on hardware), with the share inside
    the GelSight's ``press_force_range_N``."""
    pressed = [r for r in records if r.image is not None]
    first = sum(1 for r in pressed if r.captured and r.presses == 1)
    forces = np.array([r.true_press_force_N for r in pressed
                       if r.captured and np.isfinite(r.true_press_force_N)])
    summary = {"pressed": len(pressed),
               "contact_first_press": round(first / len(pressed), 4) if pressed else None,
               "repressed": sum(1 for r in records if r.presses > 1),
               "no_contact": sum(1 for r in pressed if r.reason == NO_CONTACT),
               "true_force_N": None}
    if len(forces):
        low, high = GELSIGHT.press_force_range_N
        summary["true_force_N"] = {
            "min": round(float(forces.min()), 2), "median": round(float(np.median(forces)), 2),
            "max": round(float(forces.max()), 2),
            "share_in_range": round(float(np.mean((forces >= low) & (forces <= high))), 4)}
    return summary


def robot_time_s(records) -> float:
    """The robot's time on the touches (s): from the first touch's start to the last one's end;
    0 with no touch that took any."""
    touches = [r for r in records if r.t_end_s > r.t_start_s]
    return (max(r.t_end_s for r in touches) - min(r.t_start_s for r in touches)
            if touches else 0.0)


# A reported crack's centreline point lies on a true crack when it is within CRACK_MATCH_M (plus
# that crack's half-width there) of its centreline; a true crack is found when at least
# CRACK_MATCH_SHARE of its centreline has a reported point that near, and a reported crack is
# spurious when under that share of it lies on any true crack.
CRACK_MATCH_M = 0.002
CRACK_MATCH_SHARE = 0.5


def _true_cracks(records: list[dict]) -> list[tuple[cKDTree, np.ndarray, float]]:
    """Per true crack: a tree over its centreline samples, the width (m) at each, its length."""
    out = []
    for r in records:
        line = np.asarray(r["centreline_m"], float)
        widths = np.asarray(r.get("widths_m", [0.0] * len(line)), float)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        samples = sample_polyline(line)
        s_samples = np.concatenate([[0.0], np.cumsum(np.linalg.norm(
            np.diff(samples, axis=0), axis=1))])
        out.append((cKDTree(samples), np.interp(s_samples, s, widths), float(s[-1])))
    return out


def _on_truth(points_S: np.ndarray, truths) -> tuple[np.ndarray, np.ndarray]:
    """Per point, the nearest true crack it lies on (−1: none) and the true width there (m)."""
    which = np.full(len(points_S), -1)
    width = np.full(len(points_S), np.nan)
    best = np.full(len(points_S), np.inf)
    for j, (tree, widths, _) in enumerate(truths):
        distance, nearest = tree.query(points_S[:, :2])
        on = (distance <= CRACK_MATCH_M + widths[nearest] / 2) & (distance < best)
        which[on], width[on], best[on] = j, widths[nearest[on]], distance[on]
    return which, width


def _found(points_S: np.ndarray, truths) -> list[int]:
    """The true cracks at least CRACK_MATCH_SHARE of whose centreline these points reach."""
    if not len(points_S):
        return []
    tree = cKDTree(points_S[:, :2])
    found = []
    for j, (true_tree, widths, _) in enumerate(truths):
        distance, _ = tree.query(true_tree.data)
        if np.mean(distance <= CRACK_MATCH_M + widths / 2) >= CRACK_MATCH_SHARE:
            found.append(j)
    return found


def _sampled(cracks, X_WS: RigidTransform) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every crack's centreline every 0.1 mm (structure frame), the crack each sample is of and
    the centreline length it stands for (m)."""
    points, owner, lengths = [], [], []
    for k, crack in enumerate(cracks):
        for line in crack.centrelines_W():
            p = to_structure_frame(sample_polyline(line), X_WS)
            step = np.linalg.norm(np.diff(p, axis=0), axis=1)
            points.append(p[1:])
            lengths.append(step)
            owner.append(np.full(len(step), k))
    if not points:
        return np.zeros((0, 3)), np.zeros(0, int), np.zeros(0)
    return np.concatenate(points), np.concatenate(owner), np.concatenate(lengths)


def _width_errors_mm(samples, truths, X_WS: RigidTransform) -> list[float]:
    """The tactile width samples of one edge against the true crack the edge lies on (the one
    most of its samples lie on: near a junction the nearest true crack may be the other branch,
    whose width is not this edge's), where they lie on it."""
    if not samples:
        return []
    p_S = to_structure_frame(np.array([w.p_W for w in samples]), X_WS)
    which, _ = _on_truth(p_S, truths)
    if not (which >= 0).any():
        return []
    tree, widths, _ = truths[int(np.bincount(which[which >= 0]).argmax())]
    distance, nearest = tree.query(p_S[:, :2])
    return [abs(w.width_mm - 1e3 * widths[k]) for w, d, k in zip(samples, distance, nearest)
            if w.source == "tactile" and d <= CRACK_MATCH_M + widths[k] / 2]


def crack_scores(cracks, gt: dict, X_WS: RigidTransform) -> dict:
    """The reported cracks (``drake_crack.tactile.cracks.Crack``) against the true ones: true
    cracks matched by the real verdicts' centrelines (overlap, see ``CRACK_MATCH_SHARE``) and
    missed, real verdicts lying on no true crack (spurious), true fakes covered by fake verdicts;
    the width error (mm) of every tactile width sample against the true width where it lies
    (``_width_errors_mm``), and
    the length error (%) of each matched true crack: the reported centreline lying on it against
    its length."""
    real_truths, fake_truths = _true_cracks(gt["real_cracks"]), _true_cracks(gt["fakes"])
    real = [c for c in cracks if c.verdict == "real"]
    fake = [c for c in cracks if c.verdict == "fake"]
    points, owner, lengths = _sampled(real, X_WS)
    on, _ = _on_truth(points, real_truths)
    matched = _found(points, real_truths)
    spurious = sum(1 for k in range(len(real))
                   if (owner == k).any() and np.mean(on[owner == k] >= 0) < CRACK_MATCH_SHARE)
    fake_points, _, _ = _sampled(fake, X_WS)
    width_errors = []
    for crack in real:
        for _, samples in crack.pieces:
            width_errors += _width_errors_mm(samples, real_truths, X_WS)
    length_errors = [100.0 * abs(float(lengths[on == j].sum()) - real_truths[j][2])
                     / real_truths[j][2] for j in matched]

    def summary(values):
        return ({"mean": round(float(np.mean(values)), 4), "max": round(float(np.max(values)), 4)}
                if values else None)

    return {"true_real": len(real_truths), "true_fakes": len(fake_truths),
            "matched": len(matched), "missed": len(real_truths) - len(matched),
            "spurious": spurious, "fakes_reported_fake": len(_found(fake_points, fake_truths)),
            "width_error_mm": summary(width_errors), "width_samples": len(width_errors),
            "length_error_pct": summary(length_errors)}


def true_widths_mm(points_S: np.ndarray, gt: dict) -> np.ndarray:
    """Per point (structure frame), the true width (mm) at the nearest real crack's centreline
    point; NaN without real cracks."""
    points_S = np.asarray(points_S, float).reshape(-1, 3)
    best = np.full(len(points_S), np.inf)
    widths_mm = np.full(len(points_S), np.nan)
    for tree, widths, _ in _true_cracks(gt["real_cracks"]):
        distance, nearest = tree.query(points_S[:, :2])
        closer = distance < best
        best[closer] = distance[closer]
        widths_mm[closer] = 1e3 * widths[nearest[closer]]
    return widths_mm
