"""The passive tactile baseline: raster touches over the whole structure, as in the paper's
tactile data collection ("pre-defined initial position, steps and step length in x and y; at each
position the sensor is rotated about the surface normal").

The raster steps by the GelSight view size less an overlap, keeps every view on the part, and
repeats each position at several yaw angles. The structure's pose is the fixture's (the scenario's
``structure`` placement), not a measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from drake_crack.motion.sequencer import TouchTarget, TouchTargets
from drake_crack.station.gelsight import GELSIGHT


@dataclass(frozen=True)
class PassiveScanParams:
    overlap: float = 0.2                      # share of the view shared by neighbouring touches
    yaw_deg: tuple[float, ...] = (0.0, 60.0, 120.0)  # sensor rotations at every position
    view_length_m: float = GELSIGHT.view_width_m
    view_width_m: float = GELSIGHT.view_height_m


def _axis(size: float, view: float, step: float) -> np.ndarray:
    """Centres along one axis so that views of ``view`` length tile [−size/2, size/2]."""
    span = size - view
    if span <= 0:
        return np.zeros(1)
    n = int(np.ceil(span / step)) + 1
    return np.linspace(-span / 2, span / 2, n)


def passive_targets(size_m: tuple[float, float, float], X_WS: RigidTransform,
                    params: PassiveScanParams = PassiveScanParams()) -> TouchTargets:
    """Raster targets on the top face (z_S = 0) of a part of ``size_m``, serpentine in x."""
    # Whatever the yaw, a view fits inside its bounding square of the longer side.
    view = max(params.view_length_m, params.view_width_m)
    xs = _axis(size_m[0], view, params.view_length_m * (1 - params.overlap))
    ys = _axis(size_m[1], view, params.view_width_m * (1 - params.overlap))
    targets = []
    for j, y in enumerate(ys):
        for x in (xs if j % 2 == 0 else xs[::-1]):
            for yaw in params.yaw_deg:
                R_SF = RotationMatrix.MakeZRotation(np.deg2rad(yaw)) @ \
                    RotationMatrix.MakeXRotation(np.pi)
                X_WF = X_WS @ RigidTransform(R_SF, [x, y, 0.0])
                targets.append(TouchTarget(X_WF, target_id=len(targets), edge=-1,
                                           label=f"passive yaw {yaw:g}"))
    return TouchTargets(ready=True, targets=tuple(targets))
