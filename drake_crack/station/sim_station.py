"""The simulated station: a UR5 with a GelSight on a table, a cracked structure, a RealSense-like
RGB-D camera, as one Drake Diagram exporting the station's ports (``drake_crack.station.station``
lists them).

The arm is a joint-space PD servo with gravity compensation (the controller's servoJ), its
commands interpolated over one control period; the wrist wrench is the GelSight mount's reaction
with the arm config's ``wrench_model`` errors; the camera's colour image carries sensor noise and
its depth comes from the scenario's depth model (``!Stereo``: a D435's two IR imagers rendered and
matched, ``stereo_depth``; ``!Gaussian``: the rendered depth plus noise); the GelSight's gel is
probed by a depth camera inside the pad and rendered as its webcam would see it (``drake_crack.station.gelsight``, ``gelsight_image``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (AddContactMaterial, AddRigidHydroelasticProperties, Box,
                              ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                              LightParameter, MakeRenderEngineVtk, Meshcat, MeshcatVisualizer,
                              MeshcatVisualizerParams, ProximityProperties, RenderCameraCore,
                              RenderEngineVtkParams, Rgba, Role)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains, WeldJoint
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (ConstantValueSource, MatrixGain,
                                        StateInterpolatorWithDiscreteDerivative)
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from drake_crack.scenario import CameraConfig, Gaussian, Scenario, SimUr5
from drake_crack.station import gelsight, sdf_writer as sdf, ur5
from drake_crack.station.gelsight_image import GelSightImage, TactileRenderer
from drake_crack.station.info import station_info
from drake_crack.station.renderers import GEL_PROBE_RENDERER, SCENE_RENDERER
from drake_crack.station.rgbd_noise import ColorNoise, GaussianDepth
from drake_crack.station.stereo_depth import StereoDepth
from drake_crack.station.wrist_wrench import WristWrenchSensor
from hw_ur5_rtde.streaming import ServoHold

TABLE_FRICTION = 0.6
# VTK's default 256 px shadow map leaves blocky acne on the structure; 4096 gives crisp shadows.
SHADOW_MAP_SIZE_PX = 4096
# 30 frames per second are plenty for a replay and half the cost of Drake's default 64.
MESHCAT_PERIOD_S = 1.0 / 30.0


def _add_table(plant: MultibodyPlant, scenario: Scenario) -> None:
    table = scenario.table
    size = table.size_m
    X_WT = RigidTransform([table.center_xy_m[0], table.center_xy_m[1], -size[2] / 2])
    box = Box(*size)
    props = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(TABLE_FRICTION, TABLE_FRICTION), properties=props)
    AddRigidHydroelasticProperties(resolution_hint=0.05, properties=props)
    # As for the structure (structures.build.RELAXATION_TIME_S): no dissipation of its own.
    props.AddProperty("material", "relaxation_time", 0.0)
    props.AddProperty("material", "hunt_crossley_dissipation", 0.0)
    plant.RegisterCollisionGeometry(plant.world_body(), X_WT, box, "table", props)
    plant.RegisterVisualGeometry(plant.world_body(), X_WT, box, "table_visual",
                                 np.array([*table.color, 1.0]))


def _add_occluders(plant: MultibodyPlant, parser: Parser, scenario: Scenario) -> None:
    """Visual-only boxes welded to the world. Only the RGB-D camera's renderer sees them: the gel
    probe looks through the air above the pad, where an occluder would hide the structure."""
    if not scenario.occluders:
        return
    root, model = sdf.new_sdf("occluders")
    link = sdf.sub(model, "link", name="occluders")
    for i, occluder in enumerate(scenario.occluders):
        X_WO = RigidTransform(RollPitchYaw(np.deg2rad(occluder.rpy_deg)), occluder.position_m)
        sdf.add_visual(link, f"occluder_{i}", X_WO, "box", occluder.size_m, (*occluder.color, 1.0),
                       accepting_renderers=[SCENE_RENDERER])
    (instance,) = parser.AddModelsFromString(sdf.to_text(root, "scenario occluders"), "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("occluders", instance))


def _light(config) -> LightParameter:
    return LightParameter(type=config.type, frame=config.frame, direction=config.direction,
                          position=config.position, intensity=config.intensity,
                          color=Rgba(*config.color, 1.0))


# The scenario's intrinsics follow OpenCV's convention (a real camera's calibration; pixel
# (r, c) is centred at u = c, v = r), which the labels, lifting and projections use. Drake's
# renderer centres pixel c at u = c + 0.5 for the principal point it is given; without this the
# rendered image sat half a pixel up-left of everything computed from K.
RENDER_PIXEL_CENTRE_PX = 0.5


def _camera_cores(camera: CameraConfig, width: int, height: int,
                  K: np.ndarray) -> tuple[ColorRenderCamera, DepthRenderCamera]:
    """Render cameras of ``width`` × ``height`` pixels with intrinsics ``K`` (OpenCV's convention)
    and the camera's clipping and depth range."""
    info = CameraInfo(width=width, height=height, focal_x=K[0, 0], focal_y=K[1, 1],
                      center_x=K[0, 2] + RENDER_PIXEL_CENTRE_PX,
                      center_y=K[1, 2] + RENDER_PIXEL_CENTRE_PX)
    core = RenderCameraCore(SCENE_RENDERER, info,
                            ClippingRange(camera.clipping_near_m, camera.clipping_far_m),
                            RigidTransform())
    return (ColorRenderCamera(core, False),
            DepthRenderCamera(core, DepthRange(camera.depth_min_m, camera.depth_max_m)))


def _gel_probe_camera() -> DepthRenderCamera:
    g = gelsight.GELSIGHT
    # It must see surfaces pressed through the whole gel and the floor of a crack beyond the pad.
    near = g.probe_distance_m - 2 * g.gel_thickness_m
    far = g.probe_distance_m + 0.03
    core = RenderCameraCore(GEL_PROBE_RENDERER, gelsight.gel_probe_camera_info(),
                            ClippingRange(near, far), RigidTransform())
    return DepthRenderCamera(core, DepthRange(near * 1.0001, far * 0.9999))


def _add_depth_model(builder: DiagramBuilder, scene_graph, camera: CameraConfig,
                     X_WC: RigidTransform, rgbd: RgbdSensor, seed: int):
    """The camera's depth model; returns its colour-aligned depth output. ``!Stereo`` renders
    its two IR imagers (the left one at the colour camera, the right one ``baseline_m`` along
    the camera's +x) and matches them; ``!Gaussian`` adds noise to the colour camera's depth."""
    model = camera.depth_model
    if isinstance(model, Gaussian):
        depth = builder.AddNamedSystem("camera.gaussian_depth", GaussianDepth(
            camera.width, camera.height, model, seed))
        builder.Connect(rgbd.depth_image_32F_output_port(), depth.get_input_port())
        return depth.get_output_port()
    stereo = builder.AddNamedSystem("camera.stereo_depth", StereoDepth(
        model, camera.K(), (camera.width, camera.height), seed))
    cores = _camera_cores(camera, model.ir_width, model.ir_height, model.ir_K())
    for side, X_CI in (("left", RigidTransform()),
                       ("right", RigidTransform([model.baseline_m, 0.0, 0.0]))):
        imager = builder.AddNamedSystem(f"camera.ir_{side}", RgbdSensor(
            scene_graph.world_frame_id(), X_WC @ X_CI, *cores))
        builder.Connect(scene_graph.get_query_output_port(), imager.query_object_input_port())
        builder.Connect(imager.color_image_output_port(),
                        stereo.GetInputPort(f"{side}_color_image"))
        builder.Connect(imager.depth_image_32F_output_port(),
                        stereo.GetInputPort(f"{side}_depth_image"))
    return stereo.get_output_port()


def _configure_sim_arm(plant: MultibodyPlant, instance, arm: SimUr5) -> None:
    actuator_of_joint = {plant.get_joint_actuator(JointActuatorIndex(k)).joint().index():
                         plant.get_joint_actuator(JointActuatorIndex(k))
                         for k in range(plant.num_actuators())}
    for i, name in enumerate(ur5.JOINT_NAMES):
        joint = plant.GetJointByName(name, instance)
        actuator = actuator_of_joint[joint.index()]
        actuator.set_controller_gains(PdControllerGains(p=arm.kp_Nm_per_rad[i],
                                                        d=arm.kd_Nms_per_rad[i]))
        joint.set_default_angle(arm.initial_q_rad[i])


def MakeSimStation(scenario: Scenario, meshcat: Meshcat | None = None) -> Diagram:
    """The simulated station Diagram (named ``station``) for a scenario whose arm is
    ``!SimUr5`` (``MakeStation`` chooses)."""
    arm: SimUr5 = scenario.arm
    info = station_info(scenario)

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    parser = Parser(plant)
    (ur5_instance,) = parser.AddModels(str(ur5.UR5_SDF_PATH))
    (gelsight_instance,) = parser.AddModels(str(gelsight.GELSIGHT_SDF_PATH))
    (structure_instance,) = parser.AddModels(str(info.structure.sdf))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(ur5.BASE_LINK, ur5_instance),
                     RigidTransform(arm.base_position_m))
    sensor_body = plant.GetBodyByName(gelsight.BODY_NAME, gelsight_instance)
    mount = plant.AddJoint(WeldJoint(gelsight.MOUNT_JOINT,
                                     plant.GetFrameByName(ur5.FLANGE_FRAME, ur5_instance),
                                     sensor_body.body_frame(), info.X_EG_true))
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName("structure", structure_instance), info.X_WS)
    _add_table(plant, scenario)
    _add_occluders(plant, parser, scenario)
    _configure_sim_arm(plant, ur5_instance, arm)
    plant.Finalize()

    scene_params = RenderEngineVtkParams(lights=[_light(l) for l in scenario.camera.lights],
                                         cast_shadows=scenario.camera.cast_shadows,
                                         shadow_map_size=SHADOW_MAP_SIZE_PX)
    scene_graph.AddRenderer(SCENE_RENDERER, MakeRenderEngineVtk(scene_params))
    scene_graph.AddRenderer(GEL_PROBE_RENDERER,
                            MakeRenderEngineVtk(RenderEngineVtkParams()))

    # Arm: position commands (one per control period) → desired state for the plant's PD servo,
    # plus gravity feed-forward.
    interpolator = builder.AddNamedSystem(
        "ur5.position_to_desired_state",
        StateInterpolatorWithDiscreteDerivative(6, arm.control_period_s,
                                                suppress_initial_transient=True))
    builder.Connect(interpolator.get_output_port(),
                    plant.get_desired_state_input_port(ur5_instance))
    gravity = builder.AddNamedSystem(
        "ur5.gravity_compensation",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    builder.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
    builder.Connect(gravity.get_output_port_generalized_force(),
                    plant.get_actuation_input_port(ur5_instance))
    builder.ExportInput(interpolator.get_input_port(), "ur5.position")
    builder.ExportOutput(plant.get_state_output_port(ur5_instance), "ur5.state_estimated")
    never_held = builder.AddNamedSystem("ur5.servo_hold",
                                        ConstantValueSource(AbstractValue.Make(ServoHold())))
    builder.ExportOutput(never_held.get_output_port(), "ur5.servo_hold")

    wrench = builder.AddNamedSystem(
        "ur5.wrist_wrench", WristWrenchSensor(plant, mount, sensor_body, arm.wrench_model,
                                              scenario.random_seed, arm.control_period_s))
    builder.Connect(plant.get_reaction_forces_output_port(), wrench.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), wrench.GetInputPort("body_poses"))
    joints = builder.AddNamedSystem("ur5.joint_angles", MatrixGain(
        np.hstack([np.eye(6), np.zeros((6, 6))])))
    builder.Connect(plant.get_state_output_port(ur5_instance), joints.get_input_port())
    builder.Connect(joints.get_output_port(), wrench.GetInputPort("q"))
    builder.ExportOutput(wrench.GetOutputPort("wrench_W"), "ur5.wrench_measured")
    builder.ExportOutput(wrench.GetOutputPort("true_wrench_W"), "truth.wrench_W")

    # RGB-D camera, fixed in the world.
    camera = scenario.camera
    rgbd = builder.AddNamedSystem("camera.rgbd_sensor", RgbdSensor(
        scene_graph.world_frame_id(), info.X_WC_true,
        *_camera_cores(camera, camera.width, camera.height, camera.K())))
    builder.Connect(scene_graph.get_query_output_port(), rgbd.query_object_input_port())
    color = builder.AddNamedSystem("camera.color_noise", ColorNoise(
        camera.width, camera.height, camera.color_sigma, scenario.random_seed))
    builder.Connect(rgbd.color_image_output_port(), color.get_input_port())
    builder.ExportOutput(color.get_output_port(), "camera.rgb_image")
    builder.ExportOutput(_add_depth_model(builder, scene_graph, camera, info.X_WC_true,
                                          rgbd, scenario.random_seed), "camera.depth_image")
    believed = builder.AddNamedSystem("camera.calibration",
                                      ConstantValueSource(AbstractValue.Make(info.X_WC_believed)))
    builder.ExportOutput(believed.get_output_port(), "camera.X_WC_believed")
    builder.ExportOutput(rgbd.body_pose_in_world_output_port(), "truth.camera.X_WC")

    # GelSight: the gel probed along the pad normal (see drake_crack.station.gelsight).
    probe = builder.AddNamedSystem("gelsight.gel_probe", RgbdSensor(
        plant.GetBodyFrameIdOrThrow(sensor_body.index()), gelsight.GELSIGHT.X_GV,
        _gel_probe_camera()))
    builder.Connect(scene_graph.get_query_output_port(), probe.query_object_input_port())
    height = builder.AddNamedSystem("gelsight.height", gelsight.GelSightHeightMap())
    builder.Connect(probe.depth_image_32F_output_port(), height.get_input_port())
    builder.ExportOutput(height.get_output_port(), "truth.gelsight.height_map")
    fraction = builder.AddNamedSystem("gelsight.contact", gelsight.GelContactFraction())
    builder.Connect(height.get_output_port(), fraction.get_input_port())
    builder.ExportOutput(fraction.get_output_port(), "gelsight.contact_fraction")
    tactile = builder.AddNamedSystem("gelsight.webcam", GelSightImage(
        TactileRenderer(seed=scenario.random_seed), scenario.random_seed))
    builder.Connect(height.get_output_port(), tactile.get_input_port())
    builder.ExportOutput(tactile.GetOutputPort("image"), "gelsight.image")
    builder.ExportOutput(tactile.GetOutputPort("reference_image"), "gelsight.reference_image")
    mount_calibration = builder.AddNamedSystem(
        "gelsight.calibration", ConstantValueSource(AbstractValue.Make(info.X_EC_believed)))
    builder.ExportOutput(mount_calibration.get_output_port(), "gelsight.X_EC_believed")

    builder.ExportOutput(scene_graph.get_query_output_port(), "truth.query_object")
    builder.ExportOutput(plant.get_body_poses_output_port(), "truth.body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "truth.contact_results")

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(
            role=Role.kIllustration, publish_period=MESHCAT_PERIOD_S))

    diagram = builder.Build()
    diagram.set_name("station")
    return diagram
