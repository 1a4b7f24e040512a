"""Calibration error: the poses the pipeline believes (camera hand-eye, GelSight mount) differ
from the true ones the simulation uses by a seeded offset."""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform

from drake_crack.scenario import PoseErrorConfig

# Streams of the scenario's random seed, one per calibrated pose.
CAMERA_STREAM = 0xCA11B
GELSIGHT_MOUNT_STREAM = 0x6E15


def pose_error(config: PoseErrorConfig, seed: int, stream: int) -> RigidTransform:
    """An offset of exactly ``config.translation_m`` along a seeded random direction and
    ``config.rotation_deg`` about a seeded random axis."""
    rng = np.random.default_rng([seed, stream])
    direction = rng.standard_normal(3)
    axis = rng.standard_normal(3)
    return RigidTransform(AngleAxis(np.deg2rad(config.rotation_deg), axis / np.linalg.norm(axis)),
                          config.translation_m * direction / np.linalg.norm(direction))
