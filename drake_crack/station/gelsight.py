"""The GelSight tactile sensor: geometry, webcam intrinsics and the simulated height map.

One set of numbers (``GELSIGHT``) drives the SDF model, the simulated gel and the pinhole model the
reconstruction uses (paper, Sec. III-B: ``Z_c [u v 1]^T = K [X_c Y_c Z_c 1]^T``), so simulation and
reconstruction cannot drift apart.

Sensor frame G (body ``gelsight_body``) is welded to the UR5 flange ``tool0`` by the joint
``gelsight_mount`` with identity pose; +z of G points out of the flange through the gel pad. The
webcam frame C (``webcam``) is the pinhole origin, a distance ``Z_c`` behind the pad's contact face,
with the camera convention +z along the optical axis, +x towards increasing image column (the
14 mm side of the view) and +y towards increasing image row.

How the gel is simulated: the gel surface is a height field over the pad plane, pushed in by
whatever rigid surface lies under each point *along the pad normal*. A depth camera at the webcam
origin would see down the walls of a crack (its rays fan out by up to 20° at the view's edge) and
report them as contact. So the gel is probed by a nearly orthographic depth camera placed
``probe_distance_m`` behind the gel plane on the same axis, with its focal length scaled so that
its pixel (u, v) looks at the same gel-plane point as webcam pixel (u, v) does on the undeformed
gel (rays within 0.4° of the normal: a 1 mm press shows at most 7 µm of wall).

``gelsight.height_map`` is therefore the gel's indentation indexed by gel-plane point, in webcam
pixels: pixel (u, v) ↔ gel point ``Z_c · K⁻¹ [u, v, 1]``. That is exactly the paper's flat-gel
model. The real webcam sees the *indented* gel, nearer than Z_c, so a picture of it is magnified
by Z_c / (Z_c − h) about the optical centre (≈ 2.5 % at a 0.5 mm press) and shows the gel pressed
against crack walls; tactile image synthesis must apply that perspective, so that reconstruction
through ``K`` and Z_c carries the model's real error.

The paper's sensor (Yuan et al., as used by Jiang et al.): flat pad, view 14 mm × 10.5 mm, 30 Hz,
20–30 µm resolution, 640×480 tactile images. Z_c (20 mm), the gel thickness (4 mm), the pad margin
and the housing are our choices for a sensor of that size. The gel's hydroelastic modulus
(350 kPa) makes a 5 N press indent it about 0.25 mm and 25 N about 1.6 mm, so the detector's
25 N cap trips well before the gel is squeezed flat and the housing meets the surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.common.value import AbstractValue
from pydrake.systems.sensors import CameraInfo, ImageDepth32F

from drake_crack.paths import SDF_DIR
from drake_crack.station import sdf_writer as sdf
from drake_crack.station.renderers import SCENE_RENDERER

MODEL_NAME = "gelsight"
BODY_NAME = "gelsight_body"
WEBCAM_FRAME = "webcam"
PAD_FACE_FRAME = "pad_face"
MOUNT_JOINT = "gelsight_mount"
PAD_COLLISION = "gel_pad"


@dataclass(frozen=True)
class GelSightGeometry:
    """Geometry of the sensor, metres unless the name says otherwise."""

    view_width_m: float = 0.014
    view_height_m: float = 0.0105
    image_width_px: int = 640
    image_height_px: int = 480
    Z_c_m: float = 0.020
    gel_thickness_m: float = 0.004
    pad_margin_m: float = 0.002
    length_m: float = 0.060
    housing_width_m: float = 0.032
    housing_height_m: float = 0.028
    mass_kg: float = 0.25
    gel_hydroelastic_modulus_pa: float = 3.5e5
    gel_hunt_crossley_dissipation_s_per_m: float = 5.0
    # SAP's Kelvin–Voigt dissipation adds stiffness × this × approach speed: its 0.1 s default
    # would double a slow press's force; silicone gel relaxes in milliseconds.
    gel_relaxation_time_s: float = 0.002
    probe_distance_m: float = 1.0
    # Press force per metre of indentation for a flat press over the whole pad: the calibration
    # a user makes by pressing a flat plate (a test checks it against the simulated gel).
    gel_stiffness_N_per_m: float = 21500.0
    # A press's working range of force (N): gentler shows the surface faintly, harder presses the
    # gel towards saturation.
    press_force_range_N: tuple[float, float] = (3.0, 12.0)

    @property
    def pad_size_m(self) -> tuple[float, float]:
        return (self.view_width_m + 2 * self.pad_margin_m,
                self.view_height_m + 2 * self.pad_margin_m)

    def press_depth_m(self, press_force_N: float, supported_share: float = 1.0) -> float:
        """The gel's indentation for a press force, from its calibrated stiffness; never negative
        and never more than the gel. The stiffness is a flat press's, the whole pad on the
        surface; the gel's pressure grows with its own indentation where it rests (a thin
        elastic layer, as the simulated hydroelastic gel: ``tests/test_station.py``), so where
        only ``supported_share`` (0–1] of the pad rests on the surface — the rest over a gap or
        past the part's edge — the same force presses it 1/share as deep. A real gel spreads
        its load sideways somewhat, so there this is a model."""
        if not 0.0 < supported_share <= 1.0:
            raise ValueError(f"supported_share: must be in (0, 1], got {supported_share}")
        return float(np.clip(press_force_N / (self.gel_stiffness_N_per_m * supported_share),
                             0.0, self.gel_thickness_m))

    @property
    def pixel_m(self) -> float:
        """The size of a webcam pixel on the undeformed gel plane (m)."""
        return self.view_width_m / self.image_width_px

    @property
    def focal_length_px(self) -> float:
        """f/d_x = f/d_y: the view width seen at distance Z_c fills the image width."""
        return self.image_width_px * self.Z_c_m / self.view_width_m

    @property
    def X_GC(self) -> RigidTransform:
        """Pose of the webcam frame C in the sensor frame G."""
        return RigidTransform([0.0, 0.0, self.length_m - self.Z_c_m])

    @property
    def X_GV(self) -> RigidTransform:
        """Pose of the gel-probe camera V (see the module docstring) in G, parallel to C."""
        return RigidTransform([0.0, 0.0, self.length_m - self.probe_distance_m])

    @property
    def X_GF(self) -> RigidTransform:
        """Pose of the pad's contact-face centre F in the sensor frame G (F parallel to G)."""
        return RigidTransform([0.0, 0.0, self.length_m])


GELSIGHT = GelSightGeometry()


def webcam_K(geometry: GelSightGeometry = GELSIGHT) -> np.ndarray:
    """The 3×3 intrinsic matrix of the webcam; pixel centres sit at integer (u, v)."""
    f = geometry.focal_length_px
    cx, cy = geometry.image_width_px / 2 - 0.5, geometry.image_height_px / 2 - 0.5
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def gel_probe_camera_info(geometry: GelSightGeometry = GELSIGHT) -> CameraInfo:
    """Intrinsics of the gel-probe camera: at the gel plane its pixels coincide with the webcam's."""
    K = webcam_K(geometry)
    f = K[0, 0] * geometry.probe_distance_m / geometry.Z_c_m
    return CameraInfo(width=geometry.image_width_px, height=geometry.image_height_px,
                      focal_x=f, focal_y=f, center_x=K[0, 2], center_y=K[1, 2])


def make_sdf_text(geometry: GelSightGeometry = GELSIGHT, scene_renderer: str = SCENE_RENDERER) -> str:
    """SDF of the sensor. Its visuals go to ``scene_renderer`` only: the gel probe must see
    through the housing and the pad, as the real webcam sees through the clear elastomer."""
    g = geometry
    root, model = sdf.new_sdf(MODEL_NAME)
    link = sdf.sub(model, "link", name=BODY_NAME)
    sdf.add_pose(link, RigidTransform())
    housing_len = g.length_m - g.gel_thickness_m
    w, h = g.housing_width_m, g.housing_height_m
    sdf.add_inertial(link, g.mass_kg, (0.0, 0.0, housing_len / 2),
                     g.mass_kg / 12 * np.diag([h**2 + housing_len**2, w**2 + housing_len**2,
                                               w**2 + h**2]))
    X_housing = RigidTransform([0.0, 0.0, housing_len / 2])
    sdf.add_visual(link, "housing_visual", X_housing, "box", (w, h, housing_len),
                   (0.15, 0.15, 0.17, 1.0), accepting_renderers=[scene_renderer])
    sdf.add_collision(link, "housing", X_housing, "box", (w, h, housing_len))
    pad_w, pad_h = g.pad_size_m
    X_pad = RigidTransform([0.0, 0.0, g.length_m - g.gel_thickness_m / 2])
    sdf.add_visual(link, "gel_pad_visual", X_pad, "box", (pad_w, pad_h, g.gel_thickness_m),
                   (0.85, 0.85, 0.88, 0.8), accepting_renderers=[scene_renderer])
    # A compliant box's pressure rises from its faces to its mid-plane and falls again beyond
    # it, like a free block of rubber. The gel is glued to rigid acrylic instead, so the
    # collision box is twice the gel's thickness with its mid-plane on the acrylic: over the
    # whole gel the pressure grows with indentation, p = E·δ / gel thickness. Its hidden back
    # half lies inside the housing (the same body, so they never collide).
    X_collision = RigidTransform([0.0, 0.0, g.length_m - g.gel_thickness_m])
    pad = sdf.add_collision(link, PAD_COLLISION, X_collision, "box",
                            (pad_w, pad_h, 2 * g.gel_thickness_m))
    props = sdf.sub(pad, "drake:proximity_properties")
    sdf.sub(props, "drake:compliant_hydroelastic")
    sdf.sub(props, "drake:hydroelastic_modulus", sdf.fmt([g.gel_hydroelastic_modulus_pa]))
    sdf.sub(props, "drake:hunt_crossley_dissipation",
            sdf.fmt([g.gel_hunt_crossley_dissipation_s_per_m]))
    sdf.sub(props, "drake:relaxation_time", sdf.fmt([g.gel_relaxation_time_s]))
    sdf.sub(props, "drake:mu_dynamic", "0.8")
    sdf.sub(props, "drake:mu_static", "0.8")
    for name, X in ((WEBCAM_FRAME, g.X_GC), (PAD_FACE_FRAME, g.X_GF)):
        frame = sdf.sub(model, "frame", name=name, attached_to=BODY_NAME)
        sdf.add_pose(frame, X, relative_to=BODY_NAME)
    return sdf.to_text(root, "Generated by drake_crack.station.gelsight; do not edit by hand.")


GELSIGHT_SDF_PATH = SDF_DIR / "gelsight.sdf"


def height_map_from_probe_depth(depth_m: np.ndarray,
                                geometry: GelSightGeometry = GELSIGHT) -> np.ndarray:
    """Gel indentation (metres, ≥ 0) per webcam pixel from the gel-probe camera's z-depth image.

    The gel plane lies ``probe_distance_m`` from the probe. A surface nearer than that has pushed
    into the gel by the difference; anything at or beyond the plane (a crack gap, free space,
    no return) is no contact (0). Indentation saturates at the gel thickness."""
    depth = np.asarray(depth_m, dtype=np.float32)
    indentation = np.where(np.isfinite(depth), geometry.probe_distance_m - depth, 0.0)
    return np.clip(indentation, 0.0, geometry.gel_thickness_m).astype(np.float32)


class GelSightHeightMap(LeafSystem):
    """Turns the gel-probe camera's depth render into the gel's height map.

    Input ``probe_depth_image`` (ImageDepth32F, metres, z-depth from the gel-probe camera V).
    Output ``height_map`` (numpy float32 array, rows × cols of the webcam image, metres of gel
    indentation along the pad normal at gel-plane point ``Z_c · K⁻¹ [u, v, 1]``; 0 = no contact).
    """

    def __init__(self, geometry: GelSightGeometry = GELSIGHT):
        super().__init__()
        self._geometry = geometry
        self._depth = self.DeclareAbstractInputPort(
            "probe_depth_image", AbstractValue.Make(ImageDepth32F(geometry.image_width_px,
                                                                  geometry.image_height_px)))
        empty = np.zeros((geometry.image_height_px, geometry.image_width_px), np.float32)
        self.DeclareAbstractOutputPort("height_map", lambda: AbstractValue.Make(empty),
                                       self._calc_height_map)

    def _calc_height_map(self, context, output) -> None:
        depth = self._depth.Eval(context).data[:, :, 0]
        output.set_value(height_map_from_probe_depth(depth, self._geometry))


# Gel indentation that counts as contact for the second contact signal (≈ one webcam pixel).
GEL_CONTACT_M = 2e-5


class GelContactFraction(LeafSystem):
    """Input ``height_map`` (numpy, metres); output ``fraction`` (1): the share of the pad
    indented, the simulated GelSight's contact signal (a real one's is the webcam frame's change
    from its reference, ``hw_ur5_rtde.gelsight_webcam``). Evaluating it renders the gel, so the
    detector asks for it once per webcam frame while it guards a press."""

    def __init__(self):
        super().__init__()
        self._height = self.DeclareAbstractInputPort("height_map",
                                                     AbstractValue.Make(np.zeros((1, 1))))
        self.DeclareVectorOutputPort("fraction", 1, lambda context, out: out.SetFromVector(
            [float((self._height.Eval(context) > GEL_CONTACT_M).mean())]))


def main() -> None:
    GELSIGHT_SDF_PATH.write_text(make_sdf_text())
    print(f"wrote {GELSIGHT_SDF_PATH}")


if __name__ == "__main__":
    main()

