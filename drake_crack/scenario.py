"""The typed scenario: everything that describes one inspection set-up, loaded from
``diagrams/*.yaml`` with Drake's ``yaml_load_typed``.

The arm driver is chosen by a YAML tag (``arm: !SimUr5 {...}`` or ``arm: !RtdeUr5 {...}``), in the
manner of RussTedrake/manipulation's ``station.py``. Unknown keys and wrong types are errors that
name the key. Noise defaults are taken from the real hardware (GUIDE.md) so simulation is not
flattering: RealSense D435i depth RMS ≈ 1 mm at 0.5 m growing with the square of the distance,
quantised to its 1 mm depth unit, holes at depth edges; hand-eye error ~1 mm / 0.3°;
wrist force σ 0.5 N (e-Series flange F/T) — see each field.

No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field types at run
time and needs them as real types, not strings.
"""

import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_crack.paths import DIAGRAMS_DIR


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
class RgbdNoiseConfig:
    """RealSense D435i-like image noise.

    Depth: σ(z) = ``depth_sigma_per_m2`` · z² (1 mm at 0.5 m with the default), spatially
    correlated over ``depth_noise_correlation_px``, then quantised to ``depth_unit_m`` (the D435i's
    default 1 mm). Pixels next to a depth jump larger than ``edge_jump_m`` are lost with probability
    ``edge_dropout`` (stereo holes at edges), any pixel with ``random_dropout``. Missing depth is
    NaN. Colour: Gaussian σ ``color_sigma`` in 8-bit levels."""

    depth_sigma_per_m2: float = 0.004
    depth_noise_correlation_px: float = 1.5
    depth_unit_m: float = 0.001
    edge_jump_m: float = 0.004
    edge_dropout: float = 0.6
    random_dropout: float = 0.002
    color_sigma: float = 2.0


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
    spot lights cast shadows (of the arm, of ``occluders``) in the colour image."""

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
    noise: RgbdNoiseConfig = field(default_factory=RgbdNoiseConfig)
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
    """Noise of the simulated wrist wrench: a preset, or ``custom`` with the σ fields below.

    ``ft_sensor``: an e-Series flange F/T sensor, σ 0.5 N / 0.02 N·m white noise, 1 N offset.
    ``cb3_estimated``: a CB3 estimating TCP force from joint currents, σ 3.5 N / 0.2 N·m, 5 N
    offset (its "±10 N precision"). The offset is drawn once per run; the detector's tare
    removes it."""

    preset: str = "ft_sensor"
    force_sigma_N: float = 0.5
    torque_sigma_Nm: float = 0.02
    offset_sigma_N: float = 1.0

    def sigmas(self) -> tuple[float, float, float]:
        """(force σ N, torque σ N·m, offset σ N) of the preset, or the fields for ``custom``."""
        presets = {"ft_sensor": (0.5, 0.02, 1.0), "cb3_estimated": (3.5, 0.2, 5.0)}
        if self.preset == "custom":
            return self.force_sigma_N, self.torque_sigma_Nm, self.offset_sigma_N
        return presets[self.preset]


WRENCH_PRESETS = ("ft_sensor", "cb3_estimated", "custom")


@dataclass
class SimUr5:
    """Simulated UR5: joint-space PD servo with gravity compensation, like the controller's servoJ.

    ``initial_q_rad`` is the start (home) configuration, chosen to keep the arm out of the camera's
    view. Gains are per joint (N·m/rad, N·m·s/rad). Commands arrive every ``control_period_s``
    (a CB3 servos at 125 Hz). ``repeatability_m`` (the UR5's ±0.1 mm) blurs the flange poses the
    controller reports at each touch."""

    initial_q_rad: list[float] = _list(2.24, -1.9, 1.9, -1.57, -1.57, 0.0)
    kp_Nm_per_rad: list[float] = _list(40000.0, 40000.0, 30000.0, 8000.0, 8000.0, 5000.0)
    kd_Nms_per_rad: list[float] = _list(800.0, 800.0, 600.0, 100.0, 100.0, 60.0)
    base_position_m: list[float] = _list(0.0, 0.0, 0.0)
    control_period_s: float = 0.008
    repeatability_m: float = 0.0001
    wrench_noise: WrenchNoiseConfig = field(default_factory=WrenchNoiseConfig)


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
    # The controller stops the program when commands pause longer than 1 / watchdog_hz.
    watchdog_hz: float = 2.0
    # A streamed joint command farther than this from the measured joints stops the arm (a
    # servo lags its targets by a period or two: ~0.02 rad at full speed).
    max_tracking_error_rad: float = 0.1
    # ``simulated``: the RGB-D camera and the GelSight are rendered by the simulation following
    # the real arm (hardware-in-the-loop); ``real``: a RealSense D435i and the GelSight webcam.
    sensors: str = "real"
    gelsight_device: str = "0"
    gelsight_exposure: float | None = None
    realsense_serial: str = ""
    # Start the loopback controller emulator (hw_ur5_rtde.emulator) on ``host`` = 127.0.0.1 for
    # this run, its virtual plate at the structure's top face.
    launch_emulator: bool = False


ArmDriver = Union[SimUr5, RtdeUr5]


@dataclass
class PlannerConfig:
    """Contact planning (paper Sec. III-A): contacts along each skeleton edge no further apart than
    ``spacing_fraction`` × the GelSight view length; skeleton spurs shorter than
    ``spur_prune_mm`` are pruned; branch points closer than ``branch_merge_mm`` are one crossing;
    isolated specks shorter than ``min_isolated_edge_mm`` are not touched. Depth is fitted over
    ``depth_window_px`` for positions and ``normal_window_px`` for the surface normal; depth more
    than ``depth_inlier_mm`` off a window's plane is another surface (the floor past a part's
    edge; 2 mm is five times the D435i's depth σ at the camera's 0.3 m)."""

    spacing_fraction: float = 0.8
    spur_prune_mm: float = 2.0
    branch_merge_mm: float = 1.5
    min_isolated_edge_mm: float = 1.0
    depth_window_px: int = 21
    normal_window_px: int = 41
    depth_inlier_mm: float = 2.0


@dataclass
class MotionLimits:
    """Joint-space limits for the trajectory source (well inside the UR5's 180°/s) and the
    Cartesian motion of a touch (m, m/s, s): the guarded press starts ``standoff_m`` above the
    planned surface (the camera's depth is good to about a millimetre); moves between targets
    farther apart than ``near_m`` go via ``transit_clearance_m`` above the surface."""

    max_velocity_rad_s: list[float] = _list(1.0, 1.0, 1.0, 1.5, 1.5, 1.5)
    max_acceleration_rad_s2: list[float] = _list(2.0, 2.0, 2.0, 3.0, 3.0, 3.0)
    max_jerk_rad_s3: list[float] = _list(10.0, 10.0, 10.0, 15.0, 15.0, 15.0)
    standoff_m: float = 0.003
    press_speed_m_s: float = 0.006
    approach_speed_m_s: float = 0.05
    retract_speed_m_s: float = 0.05
    dwell_s: float = 0.1
    transit_clearance_m: float = 0.03
    near_m: float = 0.025


@dataclass
class ContactDetectorConfig:
    """Force-threshold contact detection along the pad normal (N, m, s; samples are control
    ticks). With ``use_gel_signal`` the GelSight's view (``gel_contact_fraction`` of the pad
    indented) is a second contact signal — for CB3 arms, whose force is estimated."""

    threshold_N: float = 5.0
    force_cap_N: float = 25.0
    travel_limit_m: float = 0.015
    timeout_s: float = 15.0
    tare_samples: int = 5
    filter_samples: int = 3
    use_gel_signal: bool = False
    gel_contact_fraction: float = 0.3


@dataclass
class Scenario:
    """One inspection set-up. ``random_seed`` seeds every simulated noise source."""

    random_seed: int = 0
    plant_config: MultibodyPlantConfig = field(default_factory=lambda: MultibodyPlantConfig(
        time_step=0.001, contact_model="hydroelastic_with_fallback",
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


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file and the key."""


def _check_vector(value, where: str, n: int) -> None:
    if len(value) != n:
        raise ScenarioError(f"{where}: needs {n} numbers, got {len(value)} ({list(value)})")


def validate(scenario: Scenario) -> Scenario:
    """Checks the values a schema cannot (lengths, signs, choices); raises naming the key."""
    s = scenario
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
    else:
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
        _check_vector(arm.initial_q_rad, "arm.initial_q_rad", 6)
        if not 0 < arm.frequency_hz <= 500:
            raise ScenarioError(f"arm.frequency_hz: must be in (0, 500], got {arm.frequency_hz}")
    for name in ("max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3"):
        _check_vector(getattr(s.motion, name), f"motion.{name}", 6)
    _check_vector(s.gelsight.calibration_xyz_m, "gelsight.calibration_xyz_m", 3)
    _check_vector(s.gelsight.calibration_rpy_deg, "gelsight.calibration_rpy_deg", 3)
    d = s.contact_detector
    if not 0 < d.threshold_N < d.force_cap_N:
        raise ScenarioError(f"contact_detector: needs 0 < threshold_N ({d.threshold_N}) < "
                            f"force_cap_N ({d.force_cap_N})")
    if not 0 < s.planner.spacing_fraction <= 1:
        raise ScenarioError(f"planner.spacing_fraction: must be in (0, 1], "
                            f"got {s.planner.spacing_fraction}")
    if not s.planner.depth_inlier_mm > 0:
        raise ScenarioError(f"planner.depth_inlier_mm: must be > 0, "
                            f"got {s.planner.depth_inlier_mm}")
    return scenario


class _Tagged(dict):
    """A YAML mapping that carried a ``!Tag``."""

    tag: str = ""


class _TagKeepingLoader(yaml.SafeLoader):
    pass


def _construct_tagged(loader, suffix, node):
    value = _Tagged(loader.construct_mapping(node, deep=True))
    value.tag = suffix
    return value


_TagKeepingLoader.add_multi_constructor("!", _construct_tagged)


def _fields_of(schema) -> dict[str, object] | None:
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    if hasattr(schema, "__fields__"):
        return {f.name: f.type for f in schema.__fields__}
    return None


def _type_name(t) -> str:
    return getattr(t, "__name__", str(t))


def _check_schema(node, schema, where: str) -> None:
    """Walks raw YAML against the schema so a wrong key or type is reported with its dotted
    path (``yaml_load_typed`` alone says what is wrong but not where)."""
    origin = typing.get_origin(schema)
    if origin is Union:
        options = [t for t in typing.get_args(schema) if t is not type(None)]
        if node is None and type(None) in typing.get_args(schema):
            return
        if all(_fields_of(t) is not None for t in options):
            tag = getattr(node, "tag", "")
            by_name = {t.__name__: t for t in options}
            if tag not in by_name:
                raise ScenarioError(f"{where}: needs one of the tags "
                                    f"{', '.join('!' + n for n in by_name)}, got "
                                    f"{('!' + tag) if tag else 'no tag'}")
            _check_schema(node, by_name[tag], where)
        return
    if origin is list:
        if not isinstance(node, list):
            raise ScenarioError(f"{where}: must be a list, got {node!r}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(node):
            _check_schema(value, item, f"{where}[{i}]")
        return
    fields = _fields_of(schema)
    if fields is not None:
        if not isinstance(node, dict):
            raise ScenarioError(f"{where or 'scenario'}: must be a mapping, got {node!r}")
        for key, value in node.items():
            path = f"{where}.{key}" if where else str(key)
            if key not in fields:
                raise ScenarioError(f"{path}: unknown key (expected one of {sorted(fields)})")
            _check_schema(value, fields[key], path)
        return
    numeric = isinstance(node, (int, float)) and not isinstance(node, bool)
    ok = {float: numeric, int: isinstance(node, int) and not isinstance(node, bool),
          bool: isinstance(node, bool), str: isinstance(node, str)}.get(schema, True)
    if schema is np.ndarray:
        ok = isinstance(node, list)
    if not ok:
        raise ScenarioError(f"{where}: must be {_type_name(schema)}, got {node!r}")


def load_scenario(path: Union[str, Path, None] = None, data: Union[str, None] = None) -> Scenario:
    """Loads and validates a scenario from a file (default ``diagrams/sim_default.yaml``) or from
    a YAML string."""
    if data is None:
        path = Path(path) if path is not None else DIAGRAMS_DIR / "sim_default.yaml"
        if not path.exists():
            raise ScenarioError(f"scenario file not found: {path}")
    where = str(path) if data is None else "<scenario>"
    text = data if data is not None else Path(path).read_text()
    try:
        _check_schema(yaml.load(text, Loader=_TagKeepingLoader) or {}, Scenario, "")
    except yaml.YAMLError as e:
        raise ScenarioError(f"{where}: not valid YAML: {e}") from None
    except ScenarioError as e:
        raise ScenarioError(f"{where}: {e}") from None
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError, KeyError, AssertionError) as e:
        raise ScenarioError(f"{where}: {e}") from None
    try:
        return validate(scenario)
    except ScenarioError as e:
        raise ScenarioError(f"{where}: {e}") from None

