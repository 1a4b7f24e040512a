import numpy as np
import pytest
from pydrake.systems.sensors import ImageDepth32F

from drake_crack.station import gelsight
from drake_crack.station.gelsight import (GELSIGHT, GelSightHeightMap, height_map_from_probe_depth,
                                          webcam_K)


def test_committed_sdf_is_what_the_generator_writes():
    assert gelsight.GELSIGHT_SDF_PATH.read_text() == gelsight.make_sdf_text()


def test_webcam_intrinsics_show_the_papers_view_at_the_gel_plane():
    K = webcam_K()
    corners = np.array([[-0.5, -0.5, 1.0], [639.5, 479.5, 1.0]])   # outer pixel edges
    p = (np.linalg.inv(K) @ corners.T).T * GELSIGHT.Z_c_m
    np.testing.assert_allclose(p[1, :2] - p[0, :2], [0.014, 0.0105], rtol=1e-12)
    assert 20e-6 <= 0.014 / 640 <= 30e-6          # the paper's 20–30 µm resolution
    probe = gelsight.gel_probe_camera_info()
    # Probe pixels look at the same gel-plane points as webcam pixels.
    assert probe.focal_x() * GELSIGHT.Z_c_m / GELSIGHT.probe_distance_m == pytest.approx(K[0, 0])


def test_frames_sit_where_the_geometry_says():
    assert GELSIGHT.X_GF.translation()[2] - GELSIGHT.X_GC.translation()[2] == pytest.approx(
        GELSIGHT.Z_c_m)
    assert GELSIGHT.X_GF.translation()[2] - GELSIGHT.X_GV.translation()[2] == pytest.approx(
        GELSIGHT.probe_distance_m)
    pad_w, pad_h = GELSIGHT.pad_size_m
    assert pad_w > GELSIGHT.view_width_m and pad_h > GELSIGHT.view_height_m


def test_height_from_probe_depth_is_indentation_and_zero_off_contact():
    D = GELSIGHT.probe_distance_m
    depth = np.array([[D - 0.0005, D + 0.01, np.inf, D - 0.01]], np.float32)
    h = height_map_from_probe_depth(depth)
    np.testing.assert_allclose(h[0], [0.0005, 0.0, 0.0, GELSIGHT.gel_thickness_m], atol=1e-6)


def test_height_map_system_evaluates_from_a_fixed_depth_image():
    system = GelSightHeightMap()
    context = system.CreateDefaultContext()
    image = ImageDepth32F(GELSIGHT.image_width_px, GELSIGHT.image_height_px)
    image.mutable_data[:] = GELSIGHT.probe_distance_m - 0.0004
    image.mutable_data[100:120, :, 0] = np.inf
    system.get_input_port().FixValue(context, image)
    h = system.get_output_port().Eval(context)
    assert h.shape == (480, 640) and h.dtype == np.float32
    assert h[300, 300] == pytest.approx(0.0004, abs=1e-6)
    assert h[110, 320] == 0.0
