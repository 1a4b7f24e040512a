"""The typed scenario: everything that describes one inspection set-up, loaded from
``diagrams/*.yaml`` with Drake's ``yaml_load_typed``.

The arm driver is chosen by a YAML tag (``arm: !SimUr5 {...}`` or ``arm: !RtdeUr5 {...}``), in the
manner of RussTedrake/manipulation's ``station.py``. Unknown keys and wrong types are errors that
name the key. Noise defaults are taken from the real hardware (docs/facts.md) so simulation is not
flattering: RealSense D435 depth by active IR stereo (50 mm baseline, semi-global matching, 1 mm
depth unit; ``camera.depth_model``); hand-eye error ~1 mm / 0.3°;
wrist force σ 0.5 N (e-Series flange F/T) — see each field.

No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field types at run
time and needs them as real types, not strings.
"""

import dataclasses
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import ClassVar, Union

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_crack.errors import InputError, non_negative_int, read_text_file
from drake_crack.paths import DIAGRAMS_DIR, STRUCTURES_DIR
from drake_crack.typed_yaml import load_typed
from hw_ur5_rtde.emulator.config import parse_fault
from hw_ur5_rtde.streaming import StreamingConfig, stall_limit_problem


def _list(*values: float):
    return field(default_factory=lambda: list(values))


@dataclass
class StructureConfig:
    """Which structure lies on the table, and where.

    ``spec`` is a default structure's name (``s01`` … ``s10``) or a path to a spec YAML. The
    structure frame S (centre of the top face) is placed at ``position_xy_m`` in the world with
    its bottom on the table top, turned by ``yaw_deg`` about world z."""

    spec: str = "s06"
    position_xy_m: list[float] = _list(0.45, 0.0)
    yaw_deg: float = 0.0


@dataclass
class TableConfig:
    """The table; its top face is the world's z = 0 plane. Box size and centre (x, y) in metres."""

    size_m: list[float] = _list(1.2, 0.9, 0.04)
    center_xy_m: list[float] = _list(0.3, 0.0)
    color: list[float] = _list(0.33, 0.31, 0.29)


@dataclass
class LightConfig:
    """A render light, as Drake's ``LightParameter``: type ``directional``, ``point`` or ``spot``;
    ``frame`` ``world`` or ``camera``; direction and position in that frame."""

    type: str = "directional"
    frame: str = "world"
    direction: list[float] = _list(0.25, 0.15, -1.0)
    position: list[float] = _list(0.0, 0.0, 0.0)
    intensity: float = 0.8
    color: list[float] = _list(1.0, 1.0, 1.0)


@dataclass
class Gaussian:
    """Depth as a perfect render plus noise (``camera.depth_model: !Gaussian``; the model before
    active stereo, kept for comparison and for quick studies).

    σ(z) = ``depth_sigma_per_m2`` · z² (1 mm at 0.5 m with the default), spatially correlated over
    ``depth_noise_correlation_px``, then quantised to ``depth_unit_m`` (the D435i's default 1 mm).
    Pixels next to a depth jump larger than ``edge_jump_m`` are lost with probability
    ``edge_dropout`` (stereo holes at edges), any pixel with ``random_dropout``. It sees the floor
    of every gap, which no stereo camera does."""

    depth_sigma_per_m2: float = 0.004
    depth_noise_correlation_px: float = 1.5
    depth_unit_m: float = 0.001
    edge_jump_m: float = 0.004
    edge_dropout: float = 0.6
    random_dropout: float = 0.002


@dataclass
class Stereo:
    """Depth by active IR stereo as a RealSense D435 computes it (``camera.depth_model:
    !Stereo``, the default); ``drake_crack.station.stereo_depth`` says what is modelled.

    Two IR imagers ``baseline_m`` apart (the D435's 50 mm), the left one at the colour camera's
    pose, the right one to its right (+x of the camera frame), both ``ir_width`` × ``ir_height``
    with focal length ``ir_focal_px`` (the D435's depth field of view, ≈ 87° wide at 1280×720).
    The projector, midway between them, throws a fixed dot pattern (seed ``pattern_seed``;
    ``dot_density`` dots per IR pixel, Gaussian dots of σ ``dot_sigma_px``) of brightness
    ``projector_level`` over ``ambient_level`` (both × the surface's reflectance, 0–255 levels);
    the imagers blur by ``optics_blur_px`` and add ``ir_noise_sigma`` levels of noise. Matching is
    OpenCV's semi-global block matching over disparities ``min_disparity`` … ``+
    num_disparities`` with a ``block_size`` window, penalties ``p1_per_px`` / ``p2_per_px`` × the
    window's area, ``uniqueness_ratio`` (%), a left–right check of ``disp12_max_diff`` px and the
    speckle filter (``speckle_window_px``, ``speckle_range``); its disparity is refined to subpixel
    by ``refine_iterations`` rounds of gradient matching over the same window. Depth is quantised
    to ``depth_unit_m`` (the D435's default 1 mm)."""

    baseline_m: float = 0.050
    ir_width: int = 1280
    ir_height: int = 720
    ir_focal_px: float = 674.0
    pattern_seed: int = 435
    dot_density: float = 0.08
    dot_sigma_px: float = 1.0
    projector_level: float = 150.0
    ambient_level: float = 60.0
    optics_blur_px: float = 0.6
    ir_noise_sigma: float = 2.0
    min_disparity: int = 0
    num_disparities: int = 128
    block_size: int = 7
    p1_per_px: float = 8.0
    p2_per_px: float = 32.0
    uniqueness_ratio: int = 10
    disp12_max_diff: int = 1
    speckle_window_px: int = 100
    speckle_range: int = 2
    refine_iterations: int = 3
    depth_unit_m: float = 0.001

    def ir_K(self) -> np.ndarray:
        """The IR imagers' intrinsics (OpenCV convention, principal point at the image centre)."""
        return np.array([[self.ir_focal_px, 0.0, (self.ir_width - 1) / 2],
                         [0.0, self.ir_focal_px, (self.ir_height - 1) / 2],
                         [0.0, 0.0, 1.0]])


DepthModel = Union[Stereo, Gaussian]


@dataclass
class PoseErrorConfig:
    """How far a calibrated pose the pipeline believes is from the true one: a seeded offset of
    this translation (m) along a random direction and this rotation (deg) about a random axis."""

    translation_m: float = 0.001
    rotation_deg: float = 0.3


@dataclass
class CameraConfig:
    """The RGB-D camera (RealSense D435i-like: 1280×720 colour, depth aligned to it).

    The camera frame C has +z along the optical axis, +x to the right of the image and +y down.
    Its pose looks from ``position_m`` at ``look_at_m`` (world, metres) with ``image_up_W`` the
    world direction that appears towards the top of the image. Intrinsics in pixels; the default
    gives the D435i colour field of view (≈ 69° × 42°). With ``cast_shadows`` the directional and
    spot lights cast shadows (of the arm, of ``occluders``) in the colour image. The colour image
    carries Gaussian noise of σ ``color_sigma`` 8-bit levels; depth comes from ``depth_model``
    (``!Stereo`` or ``!Gaussian``), aligned to the colour image."""

    position_m: list[float] = _list(0.50, 0.0, 0.33)
    look_at_m: list[float] = _list(0.45, 0.0, 0.01)
    image_up_W: list[float] = _list(0.0, 1.0, 0.0)
    width: int = 1280
    height: int = 720
    focal_x_px: float = 920.0
    focal_y_px: float = 920.0
    center_x_px: float = 639.5
    center_y_px: float = 359.5
    clipping_near_m: float = 0.05
    clipping_far_m: float = 3.0
    depth_min_m: float = 0.28
    depth_max_m: float = 3.0
    cast_shadows: bool = False
    color_sigma: float = 2.0
    depth_model: DepthModel = field(default_factory=Stereo)
    hand_eye_error: PoseErrorConfig = field(default_factory=PoseErrorConfig)
    lights: list[LightConfig] = field(default_factory=lambda: [
        LightConfig(),
        LightConfig(type="point", frame="camera", direction=[0.0, 0.0, 1.0], intensity=0.15),
    ])

    def X_WC(self) -> RigidTransform:
        """The true pose of the camera frame C in the world."""
        p = np.asarray(self.position_m, float)
        z = np.asarray(self.look_at_m, float) - p
        if np.linalg.norm(z) < 1e-9:
            raise ValueError(f"camera.look_at_m: equals camera.position_m {self.position_m}")
        z /= np.linalg.norm(z)
        up = np.asarray(self.image_up_W, float)
        y = -(up - up.dot(z) * z)
        if np.linalg.norm(y) < 1e-9:
            raise ValueError(f"camera.image_up_W: {self.image_up_W} is parallel to the view axis")
        y /= np.linalg.norm(y)
        return RigidTransform(RotationMatrix(np.column_stack([np.cross(y, z), y, z])), p)

    def noise_summary(self) -> dict:
        """The camera's error models, for a run's records: the depth model's tag and settings."""
        model = self.depth_model
        return {"color_sigma": self.color_sigma,
                "depth_model": {"tag": type(model).__name__, **dataclasses.asdict(model)}}

    def K(self) -> np.ndarray:
        return np.array([[self.focal_x_px, 0.0, self.center_x_px],
                         [0.0, self.focal_y_px, self.center_y_px],
                         [0.0, 0.0, 1.0]])


@dataclass
class OccluderConfig:
    """A visual-only box in the world — a lamp, a person's arm — seen by the RGB-D camera only;
    with ``camera.cast_shadows`` it throws a shadow. Pose: position (m) and roll-pitch-yaw (deg)."""

    size_m: list[float] = _list(0.04, 0.30, 0.01)
    position_m: list[float] = _list(0.45, 0.0, 0.6)
    rpy_deg: list[float] = _list(0.0, 0.0, 0.0)
    color: list[float] = _list(0.2, 0.2, 0.2)


@dataclass
class GelSightConfig:
    """The GelSight on the flange. Its geometry and intrinsics are fixed by the sensor
    (``drake_crack.station.gelsight.GELSIGHT``); what varies per set-up is how well its mount is
    known: the true sensor pose on the flange differs from the CAD pose the reconstruction
    believes by ``mount_error`` (default 0.1 mm / 0.1°: a mount calibrated by touching a known
    edge, as a sub-millimetre reconstruction needs — our estimate, not a vendor figure; at the gel
    0.1° is another 0.1 mm)."""

    mount_error: PoseErrorConfig = field(
        default_factory=lambda: PoseErrorConfig(translation_m=0.0001, rotation_deg=0.1))
    # The mount calibration (hand-eye of the webcam): the webcam pose on the flange the pipeline
    # believes is the CAD pose moved by this offset (m; roll-pitch-yaw in degrees, in the flange).
    calibration_xyz_m: list[float] = _list(0.0, 0.0, 0.0)
    calibration_rpy_deg: list[float] = _list(0.0, 0.0, 0.0)

    def X_EC_believed(self, X_EC_cad: RigidTransform) -> RigidTransform:
        """The calibrated webcam pose in the flange frame E."""
        return RigidTransform(RollPitchYaw(np.deg2rad(self.calibration_rpy_deg)),
                              self.calibration_xyz_m) @ X_EC_cad


@dataclass
class WrenchNoiseConfig:
    """How the simulated wrist wrench differs from the true one: a preset, or ``custom`` with the
    fields below (N, N·m, s).

    ``force_sigma_N`` / ``torque_sigma_Nm``: white noise; ``offset_sigma_N``: an offset drawn
    once per run; ``pose_offset_sigma_N``: an offset that varies smoothly with the arm's joint
    angles (the model error of an estimate from joint currents: payload, gravity and friction
    models); ``drift_sigma_N``: a slow wander of the offset over ``drift_period_s``; ``lag_s``:
    the time constant of a first-order lag behind the true force. The detector's tare at
    standstill removes whatever offset holds at the touch's pose.

    ``ft_sensor`` — an e-Series flange F/T sensor (or an external one): σ 0.5 N / 0.02 N·m,
    1 N offset, nothing else.

    ``cb3_estimated`` — a CB3, whose TCP force is estimated from joint currents: σ 3.5 N /
    0.2 N·m white noise (a UR5 against a Robotiq FT 300 on Universal Robots' forum, "Internal
    Force Sensor properties": σ 3.6 N against 0.6 N); a pose-dependent offset σ 5 N (UR's stated
    precision of the estimate ±10 N, ±5 N·m; the same measurement read 7.5 N high); a drift σ
    1 N over a 60 s period (the same trace falls during a 30 s hold); a lag of 0.03 s (our
    assumption: UR publishes no figure, and an estimate from currents is filtered). The noise
    is white at the 125 Hz rate (UR does not say; noise correlated over the lag would average
    down more slowly). Torque: 0.2 N·m white noise only (the pipeline reads forces)."""

    preset: str = "ft_sensor"
    force_sigma_N: float = 0.5
    torque_sigma_Nm: float = 0.02
    offset_sigma_N: float = 1.0
    pose_offset_sigma_N: float = 0.0
    drift_sigma_N: float = 0.0
    drift_period_s: float = 60.0
    lag_s: float = 0.0

    def resolved(self) -> "WrenchNoiseConfig":
        """The preset's values (the fields themselves for ``custom``), a copy."""
        if self.preset == "custom":
            return dataclasses.replace(self)
        return dataclasses.replace(WRENCH_PRESET_MODELS[self.preset])


WRENCH_PRESET_MODELS = {
    "ft_sensor": WrenchNoiseConfig("ft_sensor", 0.5, 0.02, 1.0),
    "cb3_estimated": WrenchNoiseConfig("cb3_estimated", 3.5, 0.2, 0.0, pose_offset_sigma_N=5.0,
                                       drift_sigma_N=1.0, drift_period_s=60.0, lag_s=0.03),
}
WRENCH_PRESETS = (*WRENCH_PRESET_MODELS, "custom")


@dataclass
class SimUr5:
    """Simulated UR5: joint-space PD servo with gravity compensation, like the controller's servoJ.

    ``initial_q_rad`` is the start (home) configuration, chosen to keep the arm out of the camera's
    view. Gains are per joint (N·m/rad, N·m·s/rad). Commands arrive every ``control_period_s``
    (a CB3 servos at 125 Hz). ``repeatability_m`` (the UR5's ±0.1 mm) blurs the flange poses the
    controller reports at each touch; ``wrench_noise`` is how the wrist wrench is measured.

    What differs between the arms is read from these classes, never from the arm's type:
    ``simulated``, ``sensors_rendered``, ``control_period_s``, ``repeatability_m`` and
    ``wrench_model``."""

    simulated: ClassVar[bool] = True
    sensors_rendered: ClassVar[bool] = True

    initial_q_rad: list[float] = _list(2.24, -1.9, 1.9, -1.57, -1.57, 0.0)
    kp_Nm_per_rad: list[float] = _list(40000.0, 40000.0, 30000.0, 8000.0, 8000.0, 5000.0)
    kd_Nms_per_rad: list[float] = _list(800.0, 800.0, 600.0, 100.0, 100.0, 60.0)
    base_position_m: list[float] = _list(0.0, 0.0, 0.0)
    control_period_s: float = 0.008
    repeatability_m: float = 0.0001
    wrench_noise: WrenchNoiseConfig = field(default_factory=WrenchNoiseConfig)

    @property
    def wrench_model(self) -> WrenchNoiseConfig:
        """The errors of the measured wrist wrench (the preset's values)."""
        return self.wrench_noise.resolved()


@dataclass
class RtdeUr5:
    """A real UR5 over RTDE (ur_rtde). Only hosts in ``allowed_hosts`` are ever contacted.
    ``controller`` is ``cb3`` or ``e-series``; ``frequency_hz`` the RTDE rate (CB3: 125 Hz)."""

    host: str = "192.168.1.10"
    allowed_hosts: list[str] = _list()
    controller: str = "cb3"
    frequency_hz: float = 125.0
    initial_q_rad: list[float] = _list(2.24, -1.9, 1.9, -1.57, -1.57, 0.0)
    base_position_m: list[float] = _list(0.0, 0.0, 0.0)
    # The controller stops the program when commands pause longer than 1 / watchdog_hz while the
    # arm moves, or longer than 1 / idle_watchdog_hz while it rests between operations.
    watchdog_hz: float = 2.0
    idle_watchdog_hz: float = 0.1
    # Pacing, holds and the lag-aware tracking limit of the joint-target stream.
    streaming: StreamingConfig = field(default_factory=StreamingConfig)
    # ``simulated``: the RGB-D camera and the GelSight are rendered by the simulation following
    # the real arm (hardware-in-the-loop); ``real``: a RealSense D435i and the GelSight webcam.
    sensors: str = "real"
    gelsight_device: str = "0"
    gelsight_exposure: float | None = None
    realsense_serial: str = ""
    # Start the loopback controller emulator (hw_ur5_rtde.emulator) on ``host`` = 127.0.0.1 for
    # this run, its virtual plate at the structure's top face; its arm follows servoJ targets
    # this late (s): a real UR5's servoJ with a 0.1 s lookahead lags about 0.05 s.
    launch_emulator: bool = False
    emulated_servo_lag_s: float = 0.05
    # Faults the launched emulator injects, to rehearse them (``hw_ur5_rtde.emulator.config``:
    # e.g. "pstop@servoj+5" — a protective stop 5 s into the servo stream).
    emulator_faults: list[str] = _list()

    simulated: ClassVar[bool] = False

    @property
    def sensors_rendered(self) -> bool:
        """Whether the camera and GelSight images are the simulation's renders."""
        return self.sensors == "simulated"

    @property
    def control_period_s(self) -> float:
        """One RTDE cycle (s): the servo stream's period."""
        return 1.0 / self.frequency_hz

    @property
    def repeatability_m(self) -> float:
        """No blur is added: the controller's reported poses carry the arm's own."""
        return 0.0

    @property
    def wrench_model(self) -> WrenchNoiseConfig:
        """What the controller's wrist wrench is expected to be off by (it is measured, not
        simulated): a CB3's estimate from joint currents, an e-Series' flange F/T sensor."""
        preset = "cb3_estimated" if self.controller == "cb3" else "ft_sensor"
        return dataclasses.replace(WRENCH_PRESET_MODELS[preset])


ArmDriver = Union[SimUr5, RtdeUr5]


@dataclass
class PlannerConfig:
    """Contact planning (paper Sec. III-A): contacts along each skeleton edge no further apart than
    ``spacing_fraction`` × the GelSight view length; skeleton spurs shorter than
    ``spur_prune_mm`` are pruned; branch points closer than ``branch_merge_mm`` are one crossing;
    isolated specks shorter than ``min_isolated_edge_mm`` are not touched. Fragments that continue
    one another — end points at most ``join_gap_mm`` apart, each fragment (its last
    ``join_reach_mm``) pointing within ``join_angle_deg`` of the other's end or passing within
    ``join_offset_mm`` of it, the gap on the part's top face — are joined into one chain (a crack the mask threshold cut).

    Depth is fitted over ``depth_window_px`` for positions and ``normal_window_px`` for the
    surface normal (61 px: 21 mm at the camera's 0.32 m, about the pad's face, 18 × 14.5 mm,
    which rests on the surface across it; over 41 px, the view's 14 mm, the D435-like depth's
    noise tilted the planned pads from the true face by 0.6–1.4° at the median and up to
    1.4–8.3°, over 61 px by 0.3–0.7° and up to 0.6–1.4°, on the 3 and 8 mm width specs and s01,
    s05 — the hand-eye error alone is 0.3°), windows doubling up to ``max_depth_window_px`` where
    fewer than ``min_window_points`` depths are valid; depth more than ``depth_inlier_mm`` off a
    window's plane is another surface (the floor past a part's edge; 2 mm is five times the
    D435i's depth σ at the camera's 0.3 m).

    The part's top-face outline: pixels within ``top_face_tolerance_mm`` of the cracks' level,
    closed over ``top_face_close_px`` (cracks, dropouts), the level taken from a ring
    ``crack_ring_px`` (inner, outer) pixels around the crack pixels.

    A wide crack — an edge whose mask is wider than ``wide_gap_share`` of the GelSight view's
    short side (its median over the edge) — is touched with the view turned across it: the long
    side spans the gap, so both walls and their rims fall inside the view (up to a gap of nearly
    the long side), and its contacts are spaced by ``spacing_fraction`` of the short side, with
    more where the views would not hold a wall moved by ``wide_wall_margin_mm``: the hand-eye
    error moves the whole plan, by up to 1 mm + 0.3° at 0.32 m = 2.7 mm at the part for the
    default ``camera.hand_eye_error``; on hardware set it to the calibration's accuracy at the
    part (``planning.contacts.hold_both_walls``).

    With ``depth_gaps`` the contacts are planned on the visual mask together with the open gaps
    the depth sees (``planning.depth_gaps``, which says how ``depth_gap_mm``,
    ``depth_gap_min_width_mm`` and ``depth_gap_edge_band_mm`` are used). The least width, 2.5 mm,
    is under the stereo's 7 px window (3.3 mm at the part; narrower gaps it sees in specks) and
    inside the network's widths, where what the depth adds only widens a mask it also has."""

    spacing_fraction: float = 0.8
    spur_prune_mm: float = 2.0
    branch_merge_mm: float = 1.5
    min_isolated_edge_mm: float = 1.0
    join_gap_mm: float = 4.0
    join_angle_deg: float = 30.0
    join_reach_mm: float = 2.0
    join_offset_mm: float = 1.5
    depth_window_px: int = 21
    normal_window_px: int = 61
    max_depth_window_px: int = 161
    min_window_points: int = 30
    depth_inlier_mm: float = 2.0
    top_face_tolerance_mm: float = 3.0
    top_face_close_px: int = 9
    crack_ring_px: list[int] = _list(5, 15)
    wide_gap_share: float = 0.6
    wide_wall_margin_mm: float = 2.7
    depth_gaps: bool = True
    depth_gap_mm: float = 3.0
    depth_gap_min_width_mm: float = 2.5
    depth_gap_edge_band_mm: float = 6.0


@dataclass
class LineRampConfig:
    """How a pad line that the arm port held (a stalled Diagram, a lagging arm) resumes: from
    rest, its speed rising to the line's with at most this acceleration (m/s²) and jerk (m/s³)."""

    accel_m_s2: float = 0.5
    jerk_m_s3: float = 5.0


@dataclass
class MotionLimits:
    """Joint-space limits for the trajectory source (well inside the UR5's 180°/s) and the
    Cartesian motion of a touch (m, m/s, s): the guarded press starts ``standoff_m`` above the
    planned surface (the camera's depth is good to about a millimetre); moves between targets
    farther apart than ``near_m`` go via ``transit_clearance_m`` above the surface; a near target
    after a press that found the surface is a hop: its press starts ``hop_clearance_m`` above
    that surface's offset carried over (``drake_crack.motion.sequencer``). After a press
    latches, the GelSight frame is captured once the arm has stood still (every joint under
    ``rest_speed_rad_s``) for ``dwell_s`` — a servo that lags its targets is still pressing when
    they stop — or after ``settle_timeout_s`` at the latest."""

    max_velocity_rad_s: list[float] = _list(1.0, 1.0, 1.0, 1.5, 1.5, 1.5)
    max_acceleration_rad_s2: list[float] = _list(2.0, 2.0, 2.0, 3.0, 3.0, 3.0)
    max_jerk_rad_s3: list[float] = _list(10.0, 10.0, 10.0, 15.0, 15.0, 15.0)
    standoff_m: float = 0.003
    press_speed_m_s: float = 0.006
    approach_speed_m_s: float = 0.05
    retract_speed_m_s: float = 0.05
    dwell_s: float = 0.1
    rest_speed_rad_s: float = 0.002
    settle_timeout_s: float = 1.0
    transit_clearance_m: float = 0.03
    near_m: float = 0.025
    hop_clearance_m: float = 0.001
    line_resume: LineRampConfig = field(default_factory=LineRampConfig)


CONTACT_SIGNALS = ("force", "gel")


@dataclass
class ContactDetectorConfig:
    """Contact detection for the guarded press along the pad normal (N, m, s; samples are
    control ticks), and what counts as a captured press.

    ``signal`` chooses what ends a press. ``force`` — the press force (tared, averaged over
    ``filter_samples``) reaches ``threshold_N``: for a flange F/T sensor (an e-Series, or an
    external one). ``gel`` — the GelSight sees the contact and the force confirms it: for a CB3,
    whose force is estimated from joint currents (σ ≈ 3.5 N, lagging): the gel shows contact on
    ``gel_contact_fraction`` of the pad for ``gel_hold_s`` without a break (longer than one of
    its frames, so one odd frame is no contact) — the press slowing to ``gel_press_speed_m_s``
    from the first such frame —, the pad goes ``gel_press_depth_m`` past where the contact
    began
    (the press's depth: the gel's 21.5 N/mm make 0.2 mm about 4.5 N; the first frame that shows
    the contact may come up to a frame after it, 0.2 mm more at 6 mm/s), and the averaged force
    is at least ``confirm_force_N``. The gel is read at ``gel_frame_rate_hz``: a simulated one
    renders a frame at each read, as its webcam delivers them at 30 Hz; a real one's port holds
    its latest frame, so a rate at or above the arm's control rate reads it at every tick (the
    hardware file's 125). Either way, the unaveraged force past ``force_cap_N`` stops the press
    at once, ``travel_limit_m`` and ``timeout_s`` bound it.

    A capture whose GelSight frame shows contact on less than ``capture_contact_fraction`` of the
    pad was no press (a force estimate that latched on noise): the pad backs off to the standoff
    and presses again, at most ``max_repress`` times; a touch still empty is logged
    ``no_contact``, never counted as a flat surface."""

    signal: str = "force"
    threshold_N: float = 5.0
    force_cap_N: float = 25.0
    travel_limit_m: float = 0.015
    timeout_s: float = 15.0
    tare_samples: int = 5
    filter_samples: int = 3
    gel_contact_fraction: float = 0.3
    gel_hold_s: float = 0.05
    gel_press_speed_m_s: float = 0.003
    gel_press_depth_m: float = 0.0002
    confirm_force_N: float = 1.0
    gel_frame_rate_hz: float = 30.0
    capture_contact_fraction: float = 0.2
    max_repress: int = 2


@dataclass
class CracksConfig:
    """The cracks an inspection reports (``cracks.json``, ``drake_crack.tactile.cracks``).

    Width is profiled every ``profile_step_mm`` of centreline from the tactile centreline points
    within ``association_mm`` of the visual chain (from the visual mask where no touch reached;
    3 mm: the hand-eye error, ~2 mm at the part, plus half a wide crack).
    An arm the touches felt and no chain follows is a branch of its crack when it lies more than
    ``branch_offset_mm`` (or half the crack's width) off every centreline and ``branch_touches``
    touches each felt ``min_branch_mm`` of it (``tactile.cracks.tactile_branches``); a piece's
    end that runs within ``branch_offset_mm`` of a piece kept before it (real cracks first,
    longer first) for more than ``min_branch_mm`` repeats it and is cut
    (``tactile.cracks.drop_repeated_stretches``).
    A real crack is compared with the tolerable width of its ``exposure`` in
    ``tolerable_width_mm`` (defaults: ACI 224R-01 Table 4.1 — dry air or protective membrane
    0.41 mm; humidity, moist air, soil 0.30; de-icing chemicals 0.18; seawater and spray,
    wetting and drying 0.15; water-retaining structures 0.10)."""

    exposure: str = "humidity"
    tolerable_width_mm: dict[str, float] = field(default_factory=lambda: {
        "dry_air": 0.41, "humidity": 0.30, "de_icing_chemicals": 0.18, "seawater": 0.15,
        "water_retaining": 0.10})
    profile_step_mm: float = 1.0
    association_mm: float = 3.0
    branch_offset_mm: float = 0.5
    min_branch_mm: float = 2.0
    branch_touches: int = 2


@dataclass
class WideGapConfig:
    """Gaps wider than the tactile network sees, found in a tactile frame as flat gel the gel
    falls into from walls on opposite sides (``drake_crack.tactile.wide_gap``).

    The rims — pixels departing from the frame's blur by ``min_deviation`` 8-bit levels over the
    channels — cut the flat gel into regions; one is a gap when the gel falls into it along its
    rims, from opposite sides, and it is at least ``min_width_mm`` wide on the gel with its walls
    (the network misses most of a gap that wide). One the gel falls into from one side only is kept apart as one wall (a part's
    edge, or a gap whose other wall is out of view), for the reconstructor to judge by the
    part's outline. ``enabled: false`` leaves the network's mask alone."""

    enabled: bool = True
    min_width_mm: float = 3.0
    min_deviation: float = 12.0


PLANT_TIME_STEP_S = 0.008


@dataclass
class Scenario:
    """One inspection set-up. ``random_seed`` seeds every simulated noise source."""

    random_seed: int = 0
    # The plant steps 8 ms, the arm's control period (as large as a step can be: the commands
    # change every period): SAP's implicit contact is stable at that step on the gel, and the
    # presses and the reconstruction match the 4 ms step's within their noise, as 4 ms matched
    # 1 ms (BENCHMARKS.md, issue 21); the loop runs 1.4× as fast as at 4 ms.
    plant_config: MultibodyPlantConfig = field(default_factory=lambda: MultibodyPlantConfig(
        time_step=PLANT_TIME_STEP_S, contact_model="hydroelastic_with_fallback",
        discrete_contact_approximation="sap"))
    structure: StructureConfig = field(default_factory=StructureConfig)
    table: TableConfig = field(default_factory=TableConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    gelsight: GelSightConfig = field(default_factory=GelSightConfig)
    occluders: list[OccluderConfig] = field(default_factory=list)
    arm: ArmDriver = field(default_factory=SimUr5)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    motion: MotionLimits = field(default_factory=MotionLimits)
    contact_detector: ContactDetectorConfig = field(default_factory=ContactDetectorConfig)
    cracks: CracksConfig = field(default_factory=CracksConfig)
    wide_gaps: WideGapConfig = field(default_factory=WideGapConfig)


class ScenarioError(InputError):
    """A scenario file that cannot be used; the message names the file and the key."""


def _check_vector(value, where: str, n: int) -> None:
    if len(value) != n:
        raise ScenarioError(f"{where}: needs {n} numbers, got {len(value)} ({list(value)})")


def _at_least(value, where: str, low: float, strict: bool = True) -> None:
    ok = np.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        raise ScenarioError(f"{where}: must be {'>' if strict else '>='} {low:g}, got {value}")


def _within(value, where: str, low: float, high: float) -> None:
    if not (np.isfinite(value) and low <= value <= high):
        raise ScenarioError(f"{where}: must be in [{low:g}, {high:g}], got {value}")


def _check_structure(spec: str, what: str = "structure.spec") -> None:
    """A default structure's name, or a spec file that exists and reads as text (its contents
    are checked when it is built)."""
    if (STRUCTURES_DIR / f"{spec}.yaml").is_file():
        return
    if not Path(spec).exists():
        raise ScenarioError(f"{what}: {spec!r} is neither a default structure in "
                            f"{STRUCTURES_DIR} nor a spec file that exists")
    read_text_file(spec, what)


def _check_device(device: str) -> None:
    """A V4L2 index or a local device path; never a URL or a capture pipeline, which OpenCV
    would open as well."""
    text = device.strip()
    if text.isdigit():
        return
    if not text or "://" in text or "!" in text or any(c.isspace() for c in text):
        raise ScenarioError(f"arm.gelsight_device: must be a device index (0, 1, …) or a local "
                            f"device path such as /dev/video2, got {device!r}")


def _check_motion(m: "MotionLimits") -> None:
    for name in ("max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3"):
        _check_vector(getattr(m, name), f"motion.{name}", 6)
        for i, value in enumerate(getattr(m, name)):
            _at_least(value, f"motion.{name}[{i}]", 0.0)
    for i, value in enumerate(m.max_velocity_rad_s):
        # The UR5's joints turn at most 180°/s.
        _within(value, f"motion.max_velocity_rad_s[{i}]", 0.0, np.pi)
    for name in ("standoff_m", "press_speed_m_s", "approach_speed_m_s", "retract_speed_m_s",
                 "transit_clearance_m", "near_m"):
        _at_least(getattr(m, name), f"motion.{name}", 0.0)
    _at_least(m.dwell_s, "motion.dwell_s", 0.0, strict=False)
    _at_least(m.rest_speed_rad_s, "motion.rest_speed_rad_s", 0.0)
    if not m.settle_timeout_s >= m.dwell_s:
        raise ScenarioError(f"motion.settle_timeout_s: must be at least dwell_s ({m.dwell_s}), "
                            f"got {m.settle_timeout_s}")
    if not 0.0 < m.hop_clearance_m <= m.standoff_m:
        raise ScenarioError(f"motion.hop_clearance_m: must be in (0, standoff_m = "
                            f"{m.standoff_m}], got {m.hop_clearance_m}")
    if not m.transit_clearance_m > m.standoff_m:
        raise ScenarioError(f"motion.transit_clearance_m: must be above standoff_m "
                            f"({m.standoff_m}), got {m.transit_clearance_m}")
    _at_least(m.line_resume.accel_m_s2, "motion.line_resume.accel_m_s2", 0.0)
    _at_least(m.line_resume.jerk_m_s3, "motion.line_resume.jerk_m_s3", 0.0)


def _check_detector(d: "ContactDetectorConfig") -> None:
    if d.signal not in CONTACT_SIGNALS:
        raise ScenarioError(f"contact_detector.signal: must be one of {CONTACT_SIGNALS}, got "
                            f"{d.signal!r}")
    if not 0 < d.threshold_N < d.force_cap_N:
        raise ScenarioError(f"contact_detector: needs 0 < threshold_N ({d.threshold_N}) < "
                            f"force_cap_N ({d.force_cap_N})")
    if not 0 <= d.confirm_force_N < d.force_cap_N:
        raise ScenarioError(f"contact_detector: needs 0 <= confirm_force_N "
                            f"({d.confirm_force_N}) < force_cap_N ({d.force_cap_N})")
    if not 0 < d.gel_press_depth_m < d.travel_limit_m:
        raise ScenarioError(f"contact_detector.gel_press_depth_m: must be in (0, travel_limit_m "
                            f"= {d.travel_limit_m}), got {d.gel_press_depth_m}")
    _at_least(d.gel_frame_rate_hz, "contact_detector.gel_frame_rate_hz", 0.0)
    _at_least(d.gel_hold_s, "contact_detector.gel_hold_s", 0.0, strict=False)
    _at_least(d.gel_press_speed_m_s, "contact_detector.gel_press_speed_m_s", 0.0)
    if d.signal == "gel" and not d.capture_contact_fraction <= d.gel_contact_fraction:
        raise ScenarioError(f"contact_detector.capture_contact_fraction: must not exceed "
                            f"gel_contact_fraction ({d.gel_contact_fraction}), got "
                            f"{d.capture_contact_fraction} (a press the gel ended would count as "
                            f"empty)")
    _within(d.capture_contact_fraction, "contact_detector.capture_contact_fraction", 0.0, 1.0)
    _at_least(d.max_repress, "contact_detector.max_repress", 0, strict=False)
    _at_least(d.travel_limit_m, "contact_detector.travel_limit_m", 0.0)
    _at_least(d.timeout_s, "contact_detector.timeout_s", 0.0)
    _at_least(d.tare_samples, "contact_detector.tare_samples", 1, strict=False)
    _at_least(d.filter_samples, "contact_detector.filter_samples", 1, strict=False)
    if not 0 < d.gel_contact_fraction <= 1:
        raise ScenarioError(f"contact_detector.gel_contact_fraction: must be in (0, 1], got "
                            f"{d.gel_contact_fraction}")


def _check_gaussian(n: "Gaussian") -> None:
    where = "camera.depth_model"
    for name in ("depth_sigma_per_m2", "depth_noise_correlation_px", "edge_jump_m"):
        _at_least(getattr(n, name), f"{where}.{name}", 0.0, strict=False)
    _at_least(n.depth_unit_m, f"{where}.depth_unit_m", 0.0)
    for name in ("edge_dropout", "random_dropout"):
        _within(getattr(n, name), f"{where}.{name}", 0.0, 1.0)


def _check_stereo(st: "Stereo", cam: "CameraConfig") -> None:
    where = "camera.depth_model"
    for name in ("baseline_m", "ir_width", "ir_height", "ir_focal_px", "dot_density",
                 "dot_sigma_px", "projector_level", "p1_per_px", "depth_unit_m"):
        _at_least(getattr(st, name), f"{where}.{name}", 0.0)
    for name in ("ambient_level", "optics_blur_px", "ir_noise_sigma", "min_disparity",
                 "uniqueness_ratio", "disp12_max_diff", "speckle_window_px", "speckle_range",
                 "refine_iterations", "pattern_seed"):
        _at_least(getattr(st, name), f"{where}.{name}", 0.0, strict=False)
    if not st.p2_per_px > st.p1_per_px:
        raise ScenarioError(f"{where}.p2_per_px: must be above p1_per_px ({st.p1_per_px}), got "
                            f"{st.p2_per_px}")
    if st.dot_density > 1:
        raise ScenarioError(f"{where}.dot_density: dots per IR pixel, must be <= 1, got "
                            f"{st.dot_density}")
    if st.num_disparities <= 0 or st.num_disparities % 16:
        raise ScenarioError(f"{where}.num_disparities: must be a positive multiple of 16, got "
                            f"{st.num_disparities}")
    if st.block_size < 3 or st.block_size % 2 == 0:
        raise ScenarioError(f"{where}.block_size: must be odd and >= 3, got {st.block_size}")
    # The closest depth the disparity range reaches must not be farther than the camera's own
    # minimum, or the structure could fall outside what the matcher searches.
    far_m = st.ir_focal_px * st.baseline_m / max(st.min_disparity, 1e-9)
    near_m = st.ir_focal_px * st.baseline_m / (st.min_disparity + st.num_disparities)
    if not near_m <= cam.depth_min_m:
        raise ScenarioError(f"{where}.num_disparities: min_disparity + num_disparities = "
                            f"{st.min_disparity + st.num_disparities} px reaches only "
                            f"{near_m:.3f} m, above camera.depth_min_m ({cam.depth_min_m})")
    if st.min_disparity and far_m < cam.depth_min_m:
        raise ScenarioError(f"{where}.min_disparity: {st.min_disparity} px means nothing beyond "
                            f"{far_m:.3f} m is matched, below camera.depth_min_m")


def _check_noise(cam: "CameraConfig") -> None:
    _at_least(cam.color_sigma, "camera.color_sigma", 0.0, strict=False)
    if isinstance(cam.depth_model, Gaussian):
        _check_gaussian(cam.depth_model)
    else:
        _check_stereo(cam.depth_model, cam)
    for where, error in (("camera.hand_eye_error", cam.hand_eye_error),):
        _at_least(error.translation_m, f"{where}.translation_m", 0.0, strict=False)
        _at_least(error.rotation_deg, f"{where}.rotation_deg", 0.0, strict=False)


def _check_wrench_noise(noise: "WrenchNoiseConfig") -> None:
    if noise.preset != "custom":
        given = [f.name for f in fields(noise)
                 if f.name != "preset" and getattr(noise, f.name) != f.default]
        if given:
            raise ScenarioError(f"arm.wrench_noise.{given[0]}: only read with preset: custom "
                                f"(the preset {noise.preset!r} fixes it)")
        return
    for name in ("force_sigma_N", "torque_sigma_Nm", "offset_sigma_N", "pose_offset_sigma_N",
                 "drift_sigma_N", "lag_s"):
        _at_least(getattr(noise, name), f"arm.wrench_noise.{name}", 0.0, strict=False)
    _at_least(noise.drift_period_s, "arm.wrench_noise.drift_period_s", 0.0)


def _check_real_arm(arm: "RtdeUr5") -> None:
    if arm.controller not in ("cb3", "e-series"):
        raise ScenarioError(f"arm.controller: must be cb3 or e-series, got {arm.controller!r}")
    if arm.host not in arm.allowed_hosts:
        raise ScenarioError(f"arm.host: {arm.host!r} is not in arm.allowed_hosts "
                            f"{arm.allowed_hosts}")
    if arm.sensors not in ("real", "simulated"):
        raise ScenarioError(f"arm.sensors: must be real or simulated, got {arm.sensors!r}")
    if arm.launch_emulator and arm.host != "127.0.0.1":
        raise ScenarioError(f"arm.launch_emulator: the emulator binds 127.0.0.1 only, but "
                            f"arm.host is {arm.host!r}")
    if not 0 < arm.frequency_hz <= 500:
        raise ScenarioError(f"arm.frequency_hz: must be in (0, 500], got {arm.frequency_hz}")
    _at_least(arm.watchdog_hz, "arm.watchdog_hz", 0.0)
    if not 0 < arm.idle_watchdog_hz <= arm.watchdog_hz:
        raise ScenarioError(f"arm.idle_watchdog_hz: must be in (0, watchdog_hz = "
                            f"{arm.watchdog_hz}], got {arm.idle_watchdog_hz}")
    problems = arm.streaming.problems()
    if problems:
        raise ScenarioError(f"arm.streaming.{problems[0]}")
    problem = stall_limit_problem(arm.streaming.stall_limit_s, arm.watchdog_hz)
    if problem:
        raise ScenarioError(f"arm.streaming.{problem} (the driver stops a stalled stream "
                            "before the controller does)")
    _within(arm.emulated_servo_lag_s, "arm.emulated_servo_lag_s", 0.0, 1.0)
    for i, fault in enumerate(arm.emulator_faults):
        try:
            parse_fault(fault)
        except ValueError as e:
            raise ScenarioError(f"arm.emulator_faults[{i}]: {e}") from None
    _check_device(arm.gelsight_device)


def _check_cracks(c: "CracksConfig") -> None:
    for name, width in c.tolerable_width_mm.items():
        _at_least(width, f"cracks.tolerable_width_mm.{name}", 0.0)
    if c.exposure not in c.tolerable_width_mm:
        raise ScenarioError(f"cracks.exposure: must be one of {sorted(c.tolerable_width_mm)}, "
                            f"got {c.exposure!r}")
    _at_least(c.profile_step_mm, "cracks.profile_step_mm", 0.0)
    _at_least(c.association_mm, "cracks.association_mm", 0.0)
    _at_least(c.branch_offset_mm, "cracks.branch_offset_mm", 0.0)
    _at_least(c.min_branch_mm, "cracks.min_branch_mm", 0.0)
    if isinstance(c.branch_touches, bool) or c.branch_touches < 1:
        raise ScenarioError(f"cracks.branch_touches: must be an integer >= 1, "
                            f"got {c.branch_touches}")


def _check_wide_gaps(w: "WideGapConfig") -> None:
    if not isinstance(w.enabled, bool):
        raise ScenarioError(f"wide_gaps.enabled: must be true or false, got {w.enabled!r}")
    _at_least(w.min_width_mm, "wide_gaps.min_width_mm", 0.0)
    _at_least(w.min_deviation, "wide_gaps.min_deviation", 0.0)


def validate(scenario: Scenario) -> Scenario:
    """Checks the values a schema cannot (lengths, signs, ranges, choices); raises naming the
    key. Loading also checks that the structure's spec file exists."""
    s = scenario
    if isinstance(s.random_seed, bool) or s.random_seed < 0:
        raise ScenarioError(f"random_seed: must be an integer >= 0, got {s.random_seed}")
    _check_vector(s.structure.position_xy_m, "structure.position_xy_m", 2)
    _check_vector(s.table.size_m, "table.size_m", 3)
    _check_vector(s.table.center_xy_m, "table.center_xy_m", 2)
    cam = s.camera
    for name in ("position_m", "look_at_m", "image_up_W"):
        _check_vector(getattr(cam, name), f"camera.{name}", 3)
    for name in ("width", "height", "focal_x_px", "focal_y_px", "clipping_near_m", "depth_min_m"):
        if getattr(cam, name) <= 0:
            raise ScenarioError(f"camera.{name}: must be > 0, got {getattr(cam, name)}")
    if not cam.clipping_near_m < cam.depth_min_m <= cam.depth_max_m <= cam.clipping_far_m:
        raise ScenarioError("camera: needs clipping_near_m < depth_min_m <= depth_max_m <= "
                            "clipping_far_m")
    for i, light in enumerate(cam.lights):
        if light.type not in ("directional", "point", "spot"):
            raise ScenarioError(f"camera.lights[{i}].type: unknown light type {light.type!r}")
        if light.frame not in ("world", "camera"):
            raise ScenarioError(f"camera.lights[{i}].frame: must be world or camera, "
                                f"got {light.frame!r}")
    for i, occluder in enumerate(s.occluders):
        for name in ("size_m", "position_m", "rpy_deg", "color"):
            _check_vector(getattr(occluder, name), f"occluders[{i}].{name}", 3)
    try:
        cam.X_WC()
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    _check_noise(cam)
    arm = s.arm
    _check_vector(arm.initial_q_rad, "arm.initial_q_rad", 6)
    _check_vector(arm.base_position_m, "arm.base_position_m", 3)
    if isinstance(arm, SimUr5):
        _check_vector(arm.kp_Nm_per_rad, "arm.kp_Nm_per_rad", 6)
        _check_vector(arm.kd_Nms_per_rad, "arm.kd_Nms_per_rad", 6)
        if arm.wrench_noise.preset not in WRENCH_PRESETS:
            raise ScenarioError(f"arm.wrench_noise.preset: must be one of {WRENCH_PRESETS}, got "
                                f"{arm.wrench_noise.preset!r}")
        if not 0 < arm.control_period_s <= 0.1:
            raise ScenarioError(f"arm.control_period_s: must be in (0, 0.1], got "
                                f"{arm.control_period_s}")
        _at_least(arm.repeatability_m, "arm.repeatability_m", 0.0, strict=False)
        _check_wrench_noise(arm.wrench_noise)
        # The controllers hold a command for a period: a plant stepping over several would skip
        # commands.
        step = s.plant_config.time_step
        if not (np.isfinite(step) and 0 < step <= arm.control_period_s + 1e-12):
            raise ScenarioError(f"plant_config.time_step: must be in (0, arm.control_period_s = "
                                f"{arm.control_period_s:g}], got {step}")
    else:
        _check_real_arm(arm)
        if arm.controller == "cb3" and s.contact_detector.signal == "force":
            raise ScenarioError("contact_detector.signal: force on a CB3 reads its estimate from "
                                "joint currents (σ ≈ 3.5 N, lagging), which latches in the air; "
                                "use signal: gel (docs/hardware.md)")
    _check_motion(s.motion)
    _check_vector(s.gelsight.calibration_xyz_m, "gelsight.calibration_xyz_m", 3)
    _check_vector(s.gelsight.calibration_rpy_deg, "gelsight.calibration_rpy_deg", 3)
    _at_least(s.gelsight.mount_error.translation_m, "gelsight.mount_error.translation_m", 0.0,
              strict=False)
    _at_least(s.gelsight.mount_error.rotation_deg, "gelsight.mount_error.rotation_deg", 0.0,
              strict=False)
    _check_detector(s.contact_detector)
    for f in fields(PlannerConfig):
        # depth_gaps is a switch, its type checked by the loader ("must be bool"); a wide
        # crack's wall margin of 0 adds contacts only where a wall lies outside every view.
        if f.name not in ("crack_ring_px", "depth_gaps", "wide_wall_margin_mm"):
            _at_least(getattr(s.planner, f.name), f"planner.{f.name}", 0.0)
    _at_least(s.planner.wide_wall_margin_mm, "planner.wide_wall_margin_mm", 0.0, strict=False)
    _check_vector(s.planner.crack_ring_px, "planner.crack_ring_px", 2)
    if not 0 <= s.planner.crack_ring_px[0] < s.planner.crack_ring_px[1]:
        raise ScenarioError(f"planner.crack_ring_px: needs 0 <= inner < outer, got "
                            f"{s.planner.crack_ring_px}")
    if not s.planner.depth_window_px <= s.planner.max_depth_window_px:
        raise ScenarioError(f"planner.max_depth_window_px: must be at least depth_window_px "
                            f"({s.planner.depth_window_px}), got {s.planner.max_depth_window_px}")
    _check_cracks(s.cracks)
    _check_wide_gaps(s.wide_gaps)
    if not s.planner.join_angle_deg < 90:
        raise ScenarioError(f"planner.join_angle_deg: must be in (0, 90), "
                            f"got {s.planner.join_angle_deg}")
    if not 0 < s.planner.spacing_fraction <= 1:
        raise ScenarioError(f"planner.spacing_fraction: must be in (0, 1], "
                            f"got {s.planner.spacing_fraction}")
    if not 0 < s.planner.wide_gap_share <= 1:
        raise ScenarioError(f"planner.wide_gap_share: must be in (0, 1], "
                            f"got {s.planner.wide_gap_share}")
    if not s.planner.depth_inlier_mm > 0:
        raise ScenarioError(f"planner.depth_inlier_mm: must be > 0, "
                            f"got {s.planner.depth_inlier_mm}")
    return scenario


def load_scenario(path: Union[str, Path, None] = None, data: Union[str, None] = None) -> Scenario:
    """Loads and validates a scenario from a file (default ``diagrams/sim_default.yaml``) or from
    a YAML string; the structure must be a default one or a spec file that exists."""
    if data is None:
        path = Path(path) if path is not None else DIAGRAMS_DIR / "sim_default.yaml"
    where = str(path) if data is None else "<scenario>"
    scenario = load_typed(Scenario, path, data, what="scenario", error=ScenarioError)
    try:
        validate(scenario)
        _check_structure(scenario.structure.spec)
    except ScenarioError as e:
        raise ScenarioError(f"{where}: {e}") from None
    return scenario


def scenario_with(path: Union[str, Path, None] = None, structure: Union[str, None] = None,
                  seed: Union[int, None] = None) -> Scenario:
    """The scenario every command starts from: the file at ``path`` (default
    ``diagrams/sim_default.yaml``) with the command line's ``--structure`` (a default structure's
    name or a spec file) and ``--seed`` in place of the file's, when given. Bad values raise
    ``InputError`` naming the option."""
    scenario = load_scenario(path)
    if structure is not None:
        _check_structure(str(structure), "--structure")
        scenario.structure.spec = str(structure)
    if seed is not None:
        scenario.random_seed = non_negative_int(seed, "--seed")
    return scenario
