import cv2
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U
from shapely.geometry import LineString, Point

from conftest import Q_ABOVE_TABLE, solve_pad_pose
from drake_crack.geometry import CAMERA_STREAM, polygon_mask, pose_error, project_points
from drake_crack.scenario import Gaussian, PoseErrorConfig, load_scenario
from drake_crack.station import gelsight
from drake_crack.station.info import station_info
from drake_crack.station.rgbd_noise import ColorNoise, GaussianDepth, noisy_depth
from drake_crack.station.station import CONTRACT_PORTS, TRUTH_PORTS, MakeStation
from drake_crack.structures.spec import DEFAULT_NAMES, resolve_spec


@pytest.fixture(scope="module")
def station():
    scenario = load_scenario()
    return scenario, MakeStation(scenario), station_info(scenario)


def test_station_exports_the_contract_and_the_truths(station):
    _, diagram, _ = station
    inputs = {diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())}
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert inputs == {"ur5.position"}
    assert outputs == set(CONTRACT_PORTS) | set(TRUTH_PORTS)


def test_holds_position_for_one_second_with_small_wrench(station):
    scenario, diagram, _ = station
    context = diagram.CreateDefaultContext()
    q_home = np.asarray(scenario.arm.initial_q_rad)
    diagram.GetInputPort("ur5.position").FixValue(context, q_home)
    Simulator(diagram, context).AdvanceTo(1.0)
    state = diagram.GetOutputPort("ur5.state_estimated").Eval(context)
    assert np.abs(state[:6] - q_home).max() < 1e-4
    assert np.abs(state[6:]).max() < 1e-3
    # The sensor's weight is tared: at rest only the run's offset and noise remain.
    force = diagram.GetOutputPort("ur5.wrench_measured").Eval(context)[3:]
    assert np.linalg.norm(force) < 6.0


def test_wrench_at_rest_is_zero_without_noise():
    scenario = load_scenario(data="arm: !SimUr5\n  wrench_noise: {preset: custom, force_sigma_N: 0.0, "
                                  "torque_sigma_Nm: 0.0, offset_sigma_N: 0.0}\n")
    diagram = MakeStation(scenario)
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("ur5.position").FixValue(context, scenario.arm.initial_q_rad)
    Simulator(diagram, context).AdvanceTo(0.5)
    wrench = diagram.GetOutputPort("ur5.wrench_measured").Eval(context)
    assert np.abs(wrench[3:]).max() < 0.05 and np.abs(wrench[:3]).max() < 0.01


def test_believed_camera_pose_is_off_by_the_configured_hand_eye_error(station):
    _, diagram, info = station
    context = diagram.CreateDefaultContext()
    X_believed = diagram.GetOutputPort("camera.X_WC_believed").Eval(context)
    X_err = info.X_WC_true.inverse() @ X_believed
    assert np.linalg.norm(X_err.translation()) == pytest.approx(0.001, rel=1e-9)
    angle = np.rad2deg(X_err.rotation().ToAngleAxis().angle())
    assert angle == pytest.approx(0.3, rel=1e-6)
    other = info.X_WC_true @ pose_error(PoseErrorConfig(), seed=1, stream=CAMERA_STREAM)
    assert not np.allclose(other.translation(), X_believed.translation())


def test_gelsight_is_mounted_off_its_believed_pose_by_the_mount_error(station):
    scenario, diagram, info = station
    plant = diagram.GetSubsystemByName("plant")
    context = plant.CreateDefaultContext()
    X_EC_true = plant.GetFrameByName(gelsight.WEBCAM_FRAME).CalcPose(
        context, plant.GetFrameByName("tool0"))
    X_EC_believed = diagram.GetOutputPort("gelsight.X_EC_believed").Eval(
        diagram.CreateDefaultContext())
    X_err = X_EC_believed.inverse() @ X_EC_true
    error = scenario.gelsight.mount_error
    # The offset is applied at the mount, so at the webcam it is the same rotation and a
    # translation no larger than the mount's plus the rotation's lever arm.
    angle = np.rad2deg(X_err.rotation().ToAngleAxis().angle())
    assert angle == pytest.approx(error.rotation_deg, rel=1e-6)
    lever = np.deg2rad(error.rotation_deg) * gelsight.GELSIGHT.X_GC.translation()[2]
    assert 0 < np.linalg.norm(X_err.translation()) <= error.translation_m + lever + 1e-12


def _camera_gray(name: str):
    scenario = load_scenario()
    scenario.structure.spec = name
    diagram = MakeStation(scenario)
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("ur5.position").FixValue(context, scenario.arm.initial_q_rad)
    rgb = diagram.GetOutputPort("camera.rgb_image").Eval(context).data
    return rgb[..., :3].astype(np.float32).mean(axis=2), station_info(scenario)


@pytest.mark.parametrize("name", DEFAULT_NAMES)
def test_camera_image_shows_each_real_crack_darker_than_its_surroundings(name):
    gray, info = _camera_gray(name)
    spec = resolve_spec(name)
    X_CS = info.X_WC_true.inverse() @ info.X_WS
    marks = [m.outline().buffer(0.001) for m in (*spec.cracks, *spec.fakes)]
    part = spec.part_outline().buffer(-0.002)

    def sample(points):
        p_S = np.column_stack([points, np.zeros(len(points))])
        uv = project_points(X_CS.multiply(p_S.T).T, info.camera_K).astype(np.float32)
        return cv2.remap(gray, uv[:, :1], uv[:, 1:], cv2.INTER_LINEAR).ravel()

    for i, crack in enumerate(spec.cracks):
        line = LineString(crack.points_m)
        s = np.arange(0.0, line.length, 0.0005)
        centre = np.array([line.interpolate(x).coords[0] for x in s])
        tangent = np.gradient(centre, axis=0)
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        offset = crack.widths_m.max() / 2 + 0.002
        around = np.concatenate([centre + offset * normal, centre - offset * normal])
        around = np.array([p for p in around if part.contains(Point(p))
                           and not any(m.contains(Point(p)) for m in marks)])
        inside, outside = np.median(sample(centre)), np.median(sample(around))
        assert inside < 0.75 * outside, f"{name} crack {i}: {inside:.0f} vs {outside:.0f}"


def _press(diagram, info, p_S, depth_m, seconds=0.4):
    """Holds the pad face at p_S (structure frame) pushed depth_m into the part."""
    plant = diagram.GetSubsystemByName("plant")
    p_WF = info.X_WS.multiply(np.array([p_S[0], p_S[1], -depth_m]))
    q = solve_pad_pose(plant, p_WF, Q_ABOVE_TABLE)
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    diagram.GetInputPort("ur5.position").FixValue(context, q)
    Simulator(diagram, context).AdvanceTo(seconds)
    return plant, context


def test_pressing_1mm_gives_normal_force_and_a_height_map_matching_the_gap(station):
    _, diagram, info = station
    gt = info.structure.load_ground_truth()
    crack = max(gt["real_cracks"], key=lambda c: c["length_m"])
    line = LineString(crack["centreline_m"])
    plant, context = _press(diagram, info, line.interpolate(0.5, normalized=True).coords[0],
                            0.001)
    body = plant.GetBodyByName(gelsight.BODY_NAME)
    X_WG = body.EvalPoseInWorld(plant.GetMyContextFromRoot(context))
    pad_normal_W = X_WG.rotation().col(2)
    force = diagram.GetOutputPort("ur5.wrench_measured").Eval(context)[3:]
    press_force = -force @ pad_normal_W       # the plate pushes the pad back towards the flange
    lateral = np.linalg.norm(force + press_force * pad_normal_W)
    assert press_force > 3.0 and lateral < press_force, (press_force, lateral)

    height = diagram.GetOutputPort("truth.gelsight.height_map").Eval(context)
    X_CS = (X_WG @ gelsight.GELSIGHT.X_GC).inverse() @ info.X_WS
    gap = polygon_mask([{"exterior": r["exterior"], "interiors": r["interiors"]}
                        for r in gt["gap_regions"]], X_CS, info.webcam_K, height.shape,
                       plane_depth_m=gelsight.GELSIGHT.Z_c_m)
    no_contact = height <= 0.0
    iou = (gap & no_contact).sum() / (gap | no_contact).sum()
    assert 0.02 < gap.mean() < 0.9 and iou >= 0.9, iou
    # Where there is contact the indentation is about the press depth (the arm gives a little).
    assert 0.0006 < np.median(height[~no_contact]) <= 0.001 + 1e-5
    # The no-contact reference is the gel untouched: the frame departs from it where the gel is
    # shaped, over the gap, not where it lies flat on the surface (flat shades as untouched).
    frame = diagram.GetOutputPort("gelsight.image").Eval(context).astype(float)
    reference = diagram.GetOutputPort("gelsight.reference_image").Eval(context).astype(float)
    changed = np.abs(frame - reference).max(axis=2) > 20
    assert changed[no_contact].mean() > 3 * changed[~no_contact].mean(), changed.mean()


def test_pressing_flat_surface_is_contact_everywhere(station):
    _, diagram, info = station
    spec = resolve_spec(info.structure.name)
    far = [m.outline().buffer(0.012) for m in (*spec.cracks, *spec.fakes)]
    sx, sy, _ = spec.size_m
    candidates = [(x, y) for x in np.linspace(-sx / 3, sx / 3, 7) for y in np.linspace(-sy / 3, sy / 3, 5)]
    point = next(p for p in candidates if not any(f.contains(Point(p)) for f in far))
    _, context = _press(diagram, info, point, 0.0005)
    height = diagram.GetOutputPort("truth.gelsight.height_map").Eval(context)
    assert (height > 0).mean() > 0.99


def test_depth_noise_grows_with_distance_and_edges_lose_depth():
    config = Gaussian()
    rng = np.random.default_rng(0)
    flat_near = np.full((200, 200), 0.3, np.float32)
    flat_far = np.full((200, 200), 1.0, np.float32)
    sigma_near = np.nanstd(noisy_depth(flat_near, config, rng))
    sigma_far = np.nanstd(noisy_depth(flat_far, config, rng))
    assert sigma_far > 5 * sigma_near
    assert sigma_far == pytest.approx(config.depth_sigma_per_m2 * 1.0, rel=0.25)
    step = flat_near.copy()
    step[:, 100:] = 0.35
    noisy = noisy_depth(step, config, rng)
    edge_lost = np.isnan(noisy[:, 99:101]).mean()
    assert edge_lost == pytest.approx(config.edge_dropout, abs=0.1)
    assert np.isnan(noisy[:, 20:80]).mean() < 0.01
    far_out = step.copy()
    far_out[:10] = np.inf
    assert np.isnan(noisy_depth(far_out, config, rng)[:10]).all()


def test_camera_noise_systems_are_repeatable_at_a_time_and_change_between_captures():
    color_noise = ColorNoise(64, 48, 2.0, seed=3)
    depth_noise = GaussianDepth(64, 48, Gaussian(), seed=3)
    color = ImageRgba8U(64, 48)
    color.mutable_data[:] = 128
    depth = ImageDepth32F(64, 48)
    depth.mutable_data[:] = 0.4
    for system, port, image, out in ((color_noise, "color_image_true", color, "rgb_image"),
                                     (depth_noise, "depth_image_true", depth, "depth_image")):
        context = system.CreateDefaultContext()
        system.GetInputPort(port).FixValue(context, image)
        first = system.GetOutputPort(out).Eval(context).data.copy()
        assert np.array_equal(first, system.GetOutputPort(out).Eval(context).data,
                              equal_nan=True)
        context.SetTime(0.5)
        assert not np.array_equal(first, system.GetOutputPort(out).Eval(context).data,
                                  equal_nan=True)
        if out == "rgb_image":
            assert 1.0 < first[..., :3].astype(float).std() < 3.0


def test_gel_stiffness_calibration_matches_the_simulated_gel():
    """The reconstruction's gel stiffness is what a flat press on the simulated gel gives."""
    from pydrake.math import RigidTransform, RotationMatrix

    from drake_crack.tactile.probe import KinematicProbe

    probe = KinematicProbe(load_scenario())
    flat = probe.info.X_WS @ RigidTransform(RotationMatrix.MakeXRotation(np.pi),
                                            [-0.045, -0.04, 0.0])
    forces = [_press_force_N(probe, flat @ RigidTransform([0.0, 0.0, depth])) / depth
              for depth in (0.0002, 0.0004)]
    assert np.mean(forces) == pytest.approx(gelsight.GELSIGHT.gel_stiffness_N_per_m, rel=0.1)


def _press_force_N(probe, X_WF) -> float:
    """The simulated gel's hydroelastic force with the pad face at X_WF (N)."""
    from pydrake.geometry import HydroelasticContactRepresentation

    probe.place(X_WF)
    query = probe.diagram.GetOutputPort("truth.query_object").Eval(probe.context)
    surfaces, _ = query.ComputeContactSurfacesWithFallback(
        HydroelasticContactRepresentation.kPolygon)
    force = 0.0
    for surface in surfaces:
        mesh, pressure = surface.poly_mesh_W(), surface.poly_e_MN()
        force += sum(pressure.EvaluateCartesian(i, mesh.element_centroid(i)) * mesh.area(i)
                     for i in range(mesh.num_elements()))
    return force


def test_a_press_on_half_the_pad_takes_half_the_force_as_the_depth_model_says():
    """With the pad's centre over the part's edge half the pad rests on the part: the simulated
    gel pushes back with half a flat press's force for the same depth, which is what
    ``press_depth_m``'s supported share assumes (the reconstruction of a press over a wide gap
    or past the edge)."""
    from pydrake.math import RigidTransform, RotationMatrix

    from drake_crack.structures.spec import resolve_spec
    from drake_crack.tactile.probe import KinematicProbe
    from drake_crack.tactile.reconstruction import supported_share

    scenario = load_scenario()
    probe = KinematicProbe(scenario)
    sx = resolve_spec(scenario.structure.spec).size_m[0] / 2
    down = RotationMatrix.MakeXRotation(np.pi)
    depth = 0.0003
    flat = _press_force_N(probe, probe.info.X_WS @ RigidTransform(down, [-0.045, -0.04, 0.0])
                          @ RigidTransform([0.0, 0.0, depth]))
    half = _press_force_N(probe, probe.info.X_WS @ RigidTransform(down, [-sx, -0.04, 0.0])
                          @ RigidTransform([0.0, 0.0, depth]))
    assert half / flat == pytest.approx(0.5, abs=0.03)
    # The share read off the view (the gel the surface does not reach), margins carried on.
    share = supported_share(probe.height_map() <= 0.0)
    assert share == pytest.approx(half / flat, abs=0.03)
    assert gelsight.GELSIGHT.press_depth_m(half, share) == pytest.approx(depth, rel=0.08)


def test_rendered_pixels_line_up_with_labels_drawn_from_the_intrinsics():
    """A yawed box face rendered by the scene camera covers the pixels ``polygon_mask`` draws
    from the scenario's K (OpenCV convention: pixel c centred at u = c). Drake's renderer centres
    pixels half a pixel further; uncorrected, labels and lifting sat 0.5 px off the image."""
    from pydrake.geometry import (Box, GeometryInstance, MakeRenderEngineVtk, PerceptionProperties,
                                  RenderEngineVtkParams, RenderLabel, SceneGraph)
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import RgbdSensor

    from drake_crack.station.renderers import SCENE_RENDERER
    from drake_crack.station.sim_station import _camera_cores

    camera = load_scenario().camera
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.AddRenderer(SCENE_RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    source = scene_graph.RegisterSource("test")
    X_WS = RigidTransform(RotationMatrix.MakeZRotation(0.37), [0.004, -0.003, 0.5])
    half = (0.06, 0.04)
    box = GeometryInstance(X_WS @ RigidTransform([0, 0, 0.005]), Box(2 * half[0], 2 * half[1],
                                                                      0.01), "box")
    properties = PerceptionProperties()
    properties.AddProperty("label", "id", RenderLabel(1))
    box.set_perception_properties(properties)
    scene_graph.RegisterAnchoredGeometry(source, box)
    _, depth_camera = _camera_cores(camera, camera.width, camera.height, camera.K())
    sensor = builder.AddSystem(RgbdSensor(scene_graph.world_frame_id(), RigidTransform(),
                                          depth_camera))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    depth = sensor.depth_image_32F_output_port().Eval(
        sensor.GetMyContextFromRoot(context)).data[..., 0]
    rendered = np.isfinite(depth) & (depth < 1.0)
    sx, sy = half
    drawn = polygon_mask([{"exterior": [[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]],
                           "interiors": []}], X_WS, camera.K(), rendered.shape)
    perimeter_px = cv2.countNonZero(cv2.morphologyEx(drawn.astype(np.uint8), cv2.MORPH_GRADIENT,
                                                     np.ones((3, 3), np.uint8)))
    assert rendered.sum() > 10000
    assert (rendered ^ drawn).sum() <= 0.02 * perimeter_px
