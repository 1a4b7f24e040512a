"""Ground-truth masks in the RGB-D camera's image, rasterised from the structure's ground truth
with the camera's *true* pose (labels are truth; the pipeline only ever gets the believed pose).
A mark is labelled where its outline covers a pixel centre and along its centreline's pixels, so
a hairline narrower than a pixel is a connected line (issue 25), not dots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_crack.geometry import polygon_mask, polyline_mask
from drake_crack.station.info import StationInfo


@dataclass(frozen=True)
class CameraLabels:
    """Boolean masks (rows × cols of the camera image)."""

    real: np.ndarray      # real crack openings on the top face
    fake: np.ndarray      # painted fakes
    part: np.ndarray      # the structure's top face, cracks included

    def roi_box(self, margin_px: int = 16) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1) bounding the part, with a margin, clipped to the image."""
        rows, cols = np.nonzero(self.part)
        h, w = self.part.shape
        return (max(int(rows.min()) - margin_px, 0), min(int(rows.max()) + margin_px + 1, h),
                max(int(cols.min()) - margin_px, 0), min(int(cols.max()) + margin_px + 1, w))


def camera_labels(info: StationInfo, shape: tuple[int, int]) -> CameraLabels:
    gt = info.structure.load_ground_truth()
    X_CS = info.X_WC_true.inverse() @ info.X_WS
    sx, sy = gt["size_m"][0] / 2, gt["size_m"][1] / 2
    part = [{"exterior": [[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]], "interiors": []}]

    def mask(records) -> np.ndarray:
        polygons = [p for r in records for p in r["outline_m"]]
        return (polygon_mask(polygons, X_CS, info.camera_K, shape)
                | polyline_mask([r["centreline_m"] for r in records], X_CS, info.camera_K, shape))

    return CameraLabels(real=mask(gt["real_cracks"]), fake=mask(gt["fakes"]),
                        part=polygon_mask(part, X_CS, info.camera_K, shape))
