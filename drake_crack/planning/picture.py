"""The contact plan drawn over the camera image, like the paper's Fig. 1: the visual mask
(translucent blue) and the open gaps the depth added to it (translucent orange), its skeleton
(yellow), key points (red), contacts (green) with the sensor's
footprint (the 14 × 10.5 mm view, projected through the believed camera pose), and the part's
top-face outline estimated from depth (magenta)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pydrake.math import RigidTransform

from drake_crack.geometry import project_points
from drake_crack.planning.contacts import ContactPlan
from drake_crack.station.gelsight import GELSIGHT


def plan_overlay(rgb: np.ndarray, mask: np.ndarray, plan: ContactPlan, K: np.ndarray,
                 X_WC: RigidTransform) -> np.ndarray:
    """BGR picture of the plan."""
    image = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2BGR)
    tint = image.copy()
    tint[np.asarray(mask, bool)] = (255, 120, 0)
    if plan.depth_gaps is not None:
        tint[plan.depth_gaps] = (0, 140, 255)
    image = cv2.addWeighted(tint, 0.45, image, 0.55, 0)
    if plan.skeleton is not None:
        image[plan.skeleton] = (0, 230, 255)
    X_CW = X_WC.inverse()
    if len(plan.part_outline_W) >= 3:
        uv = project_points(X_CW.multiply(np.asarray(plan.part_outline_W).T).T, K)
        cv2.polylines(image, [np.round(uv).astype(np.int32)], True, (255, 0, 255), 1, cv2.LINE_AA)
    half = np.array([GELSIGHT.view_width_m, GELSIGHT.view_height_m]) / 2
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    for contact in plan.contacts:
        p_W = contact.p_W + corners @ contact.R_W[:, :2].T
        uv = project_points(X_CW.multiply(p_W.T).T, K)
        cv2.polylines(image, [np.round(uv).astype(np.int32)], True, (0, 160, 0), 1, cv2.LINE_AA)
        centre = project_points(X_CW.multiply(contact.p_W.reshape(3, 1)).T, K)[0]
        cv2.circle(image, tuple(np.round(centre).astype(int)), 3, (0, 255, 0), -1, cv2.LINE_AA)
    for (row, col), _ in plan.key_points:
        cv2.circle(image, (int(col), int(row)), 4, (0, 0, 255), -1, cv2.LINE_AA)
    cv2.putText(image, plan.message, (12, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2,
                cv2.LINE_AA)
    return image


def write_plan_overlay(path: str | Path, rgb: np.ndarray, mask: np.ndarray, plan: ContactPlan,
                       K: np.ndarray, X_WC: RigidTransform) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), plan_overlay(rgb, mask, plan, K, X_WC))
    return path
