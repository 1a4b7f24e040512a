"""Small helpers to emit SDFormat 1.9 from Python, so our model files are generated from the
published parameters instead of being edited by hand."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Sequence

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw


def fmt(values: Sequence[float]) -> str:
    """Space-separated numbers with enough digits to round-trip micrometre geometry."""
    return " ".join(f"{(0.0 if abs(float(v)) < 1e-12 else float(v)):.10g}" for v in values)


def pose_text(X: RigidTransform) -> str:
    rpy = RollPitchYaw(X.rotation()).vector()
    return fmt(np.concatenate([X.translation(), rpy]))


def sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    element = ET.SubElement(parent, tag, attrib)
    if text is not None:
        element.text = text
    return element


def add_pose(parent: ET.Element, X: RigidTransform, relative_to: str | None = None) -> None:
    attrib = {"relative_to": relative_to} if relative_to else {}
    sub(parent, "pose", pose_text(X), **attrib)


def add_inertial(link: ET.Element, mass_kg: float, p_LCm: Sequence[float],
                 I_Cm_L: np.ndarray) -> None:
    """Mass, centre of mass and the rotational inertia about it, all in the link frame L."""
    inertial = sub(link, "inertial")
    sub(inertial, "pose", fmt([*p_LCm, 0.0, 0.0, 0.0]))
    sub(inertial, "mass", fmt([mass_kg]))
    inertia = sub(inertial, "inertia")
    for name, (i, j) in {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2),
                         "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}.items():
        sub(inertia, name, fmt([I_Cm_L[i, j]]))


def add_shape(parent: ET.Element, shape: str, size: Sequence[float]) -> None:
    geometry = sub(parent, "geometry")
    if shape == "cylinder":
        cylinder = sub(geometry, "cylinder")
        sub(cylinder, "radius", fmt([size[0]]))
        sub(cylinder, "length", fmt([size[1]]))
    elif shape == "box":
        sub(sub(geometry, "box"), "size", fmt(size))
    else:
        raise ValueError(f"unsupported shape '{shape}'")


def add_visual(link: ET.Element, name: str, X_LG: RigidTransform, shape: str,
               size: Sequence[float], rgba: Sequence[float],
               accepting_renderers: Sequence[str] = ()) -> ET.Element:
    visual = sub(link, "visual", name=name)
    add_pose(visual, X_LG)
    add_shape(visual, shape, size)
    material = sub(visual, "material")
    sub(material, "diffuse", fmt(rgba))
    for renderer in accepting_renderers:
        sub(visual, "drake:accepting_renderer", renderer)
    return visual


def add_collision(link: ET.Element, name: str, X_LG: RigidTransform, shape: str,
                  size: Sequence[float]) -> ET.Element:
    collision = sub(link, "collision", name=name)
    add_pose(collision, X_LG)
    add_shape(collision, shape, size)
    return collision


def new_sdf(model_name: str) -> tuple[ET.Element, ET.Element]:
    root = ET.Element("sdf", {"version": "1.9", "xmlns:drake": "http://drake.mit.edu"})
    model = sub(root, "model", name=model_name)
    return root, model


def to_text(root: ET.Element, header_comment: str) -> str:
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return f'<?xml version="1.0"?>\n<!-- {header_comment} -->\n{body}\n'
