import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_crack.station import ur5


@pytest.fixture(scope="module")
def arm():
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(ur5.UR5_SDF_PATH))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(ur5.BASE_LINK))
    plant.Finalize()
    return plant


def test_committed_sdf_is_what_the_generator_writes():
    assert ur5.UR5_SDF_PATH.read_text() == ur5.make_sdf_text()


def test_forward_kinematics_matches_dh_at_50_random_configurations(arm):
    context = arm.CreateDefaultContext()
    tool0 = arm.GetFrameByName(ur5.FLANGE_FRAME)
    rng = np.random.default_rng(42)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        arm.SetPositions(context, q)
        X_model = tool0.CalcPoseInWorld(context)
        X_dh = ur5.X_0E(q)
        assert np.linalg.norm(X_model.translation() - X_dh.translation()) < 1e-6
        assert np.abs(X_model.rotation().matrix() - X_dh.rotation().matrix()).max() < 1e-6


def test_zero_configuration_flange_is_where_ur_publishes_it():
    # UR5 at q = 0: flange at (−817.25, −191.45, −5.49) mm in the base frame.
    p = ur5.X_0E(np.zeros(6)).translation()
    np.testing.assert_allclose(p, [-0.81725, -0.19145, -0.005491], atol=1e-5)


def test_joints_carry_the_published_limits(arm):
    for i, name in enumerate(ur5.JOINT_NAMES):
        joint = arm.GetJointByName(name)
        assert joint.position_upper_limits()[0] == pytest.approx(2 * np.pi)
        assert joint.position_lower_limits()[0] == pytest.approx(-2 * np.pi)
        assert joint.velocity_upper_limits()[0] == pytest.approx(np.pi)
    efforts = [arm.get_joint_actuator(a).effort_limit() for a in arm.GetJointActuatorIndices()]
    np.testing.assert_allclose(efforts, [150, 150, 150, 28, 28, 28])


def test_links_carry_the_published_masses(arm):
    for name, mass in zip(ur5.LINK_NAMES, ur5.MASS_KG):
        assert arm.GetBodyByName(name).default_mass() == pytest.approx(mass)
    wrist_2 = arm.GetBodyByName("wrist_2_link")
    np.testing.assert_allclose(wrist_2.default_com(), [0.0, 0.0018, 0.01634])


def test_every_link_has_primitive_collision_geometry():
    sdf = ur5.make_sdf_text()
    for name in (ur5.BASE_LINK, *ur5.LINK_NAMES):
        assert f'<collision name="{name}_collision_0">' in sdf
    assert "<mesh>" not in sdf
