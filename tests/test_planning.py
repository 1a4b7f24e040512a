from dataclasses import replace

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F

from drake_crack.planning.contacts import (EMPTY_MASK_MESSAGE, footprint_coverage,
                                           plan_contacts, select_along, spacing_m)
from drake_crack.planning.depth_gaps import find_depth_gaps
from drake_crack.planning.lifting import DepthError, lift_pixels
from drake_crack.planning.part_outline import top_face_outline_W
from drake_crack.planning.picture import plan_overlay
from drake_crack.skeleton import KEY_BRANCH, KEY_END, skeleton_graph, thin
from drake_crack.planning.system import ContactPlanner
from drake_crack.scenario import PlannerConfig, load_scenario
from drake_crack.vision.segmenter import VisualSegmentation

H, W = 720, 1280
K = np.array([[920.0, 0, 639.5], [0, 920.0, 359.5], [0, 0, 1]])
X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.33])
PARAMS = PlannerConfig()


def plane_depth(X_WC=X_WC, normal_W=(0.0, 0.0, 1.0), noise_m=0.0005, seed=0):
    """Depth of the plane through the world origin with the given normal, 1 mm quantised."""
    v, u = np.mgrid[0:H, 0:W]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    d_W = rays @ X_WC.rotation().matrix().T
    n = np.asarray(normal_W) / np.linalg.norm(normal_W)
    t = -(X_WC.translation() @ n) / (d_W @ n)
    depth = t + np.random.default_rng(seed).normal(0, noise_m, t.shape)
    return (np.round(depth / 0.001) * 0.001).astype(np.float32)


def lift_exact(points_uv, X_WC=X_WC, normal_W=(0.0, 0.0, 1.0)):
    rays = np.column_stack([(points_uv[:, 0] - K[0, 2]) / K[0, 0],
                            (points_uv[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(points_uv))])
    d_W = rays @ X_WC.rotation().matrix().T
    n = np.asarray(normal_W) / np.linalg.norm(normal_W)
    t = -(X_WC.translation() @ n) / (d_W @ n)
    return X_WC.translation() + d_W * t[:, None]


def draw(polylines, width=4):
    mask = np.zeros((H, W), np.uint8)
    for line in polylines:
        cv2.polylines(mask, [np.asarray(line, np.int32)], False, 1, width)
    return mask > 0


CURVE = [[400 + 4 * i, int(360 + 60 * np.sin(i / 15))] for i in range(100)]
SHAPES = {
    # name: (polylines, end points, branch points, edges)
    "line": ([[[400, 360], [800, 380]]], 2, 0, 1),
    "curve": ([CURVE], 2, 0, 1),
    "Y": ([[[640, 360], [640, 160]], [[640, 360], [470, 460]], [[640, 360], [810, 460]]], 3, 1, 3),
    "X": ([[[440, 160], [840, 560]], [[440, 560], [840, 160]]], 4, 1, 4),
    "loop": ([[[640 + 150 * np.cos(a), 360 + 150 * np.sin(a)]
               for a in np.linspace(0, 2 * np.pi, 200)]], 0, 0, 1),
    "two": ([[[300, 200], [600, 220]], [[700, 500], [1000, 450]]], 4, 0, 2),
}


def _distance_to_polylines(points, polylines_W):
    segments = [(a, b) for line in polylines_W for a, b in zip(line[:-1], line[1:])]
    best = np.full(len(points), np.inf)
    for a, b in segments:
        t = np.clip(((points - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1))
    return best


@pytest.mark.parametrize("name", SHAPES)
def test_plans_on_masks_of_known_topology(name):
    polylines, n_end, n_branch, n_edges = SHAPES[name]
    plan = plan_contacts(draw(polylines), plane_depth(), K, X_WC, PARAMS)
    kinds = [k for _, k in plan.key_points]
    assert (kinds.count(KEY_END), kinds.count(KEY_BRANCH), len(plan.edges)) == (
        n_end, n_branch, n_edges), plan.message
    for edge in plan.edges:
        on = np.array([c.p_W for c in plan.contacts_on(edge)])
        steps = np.linalg.norm(np.diff(on, axis=0), axis=1)
        assert len(on) >= 2 and steps.max() < spacing_m(PARAMS)
    assert footprint_coverage(plan) >= 0.99
    truth_W = [lift_exact(np.asarray(line, float)) for line in polylines]
    distance = _distance_to_polylines(np.array([c.p_W for c in plan.contacts]), truth_W)
    assert distance.max() < 0.001
    # Key points shared by edges carry one contact.
    pixels = [c.pixel_rc for c in plan.contacts]
    assert len(pixels) == len(set(pixels))
    for c in plan.contacts:
        R = c.R_W
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert R[:, 2] @ [0, 0, -1] > 0.999      # the pad presses straight down on the table


def test_branch_point_contact_is_shared_by_its_edges():
    plan = plan_contacts(draw(SHAPES["Y"][0]), plane_depth(), K, X_WC, PARAMS)
    branch = [c for c in plan.contacts if c.kind == KEY_BRANCH]
    assert len(branch) == 1 and len(branch[0].edges) == 3


def test_view_long_side_points_to_the_nearest_contact_on_the_crack():
    plan = plan_contacts(draw(SHAPES["line"][0]), plane_depth(), K, X_WC, PARAMS)
    along = plan.edges[0][-1] - plan.edges[0][0]
    along /= np.linalg.norm(along)
    for c in plan.contacts:
        assert abs(c.R_W[:, 0] @ along) > 0.98


def test_tilted_surface_is_touched_perpendicularly():
    normal = RotationMatrix(RollPitchYaw(np.deg2rad([20.0, -10.0, 0.0]))).matrix()[:, 2]
    depth = plane_depth(normal_W=normal)
    plan = plan_contacts(draw(SHAPES["line"][0]), depth, K, X_WC, PARAMS)
    for c in plan.contacts:
        angle = np.rad2deg(np.arccos(np.clip(-c.R_W[:, 2] @ normal, -1, 1)))
        assert angle < 2.0
    truth = [lift_exact(np.asarray(SHAPES["line"][0][0], float), normal_W=normal)]
    assert _distance_to_polylines(np.array([c.p_W for c in plan.contacts]), truth).max() < 0.001


def test_a_crack_near_the_part_edge_is_touched_square_to_the_top_face():
    # A crack 5 mm inside the part's edge: the normal windows hold the floor past the edge too,
    # 10 mm down, which a least-squares plane through both tilts 20° or more towards; the
    # depth's noise and quantisation alone tilt these normals up to 2°.
    mask = draw(SHAPES["line"][0])
    depth = plane_depth()
    depth[385:] += 0.010
    plan = plan_contacts(mask, depth, K, X_WC, PARAMS)
    for c in plan.contacts:
        assert np.rad2deg(np.arccos(np.clip(c.R_W[:, 2] @ [0, 0, -1], -1, 1))) < 3.0
    truth = [lift_exact(np.asarray(SHAPES["line"][0][0], float))]
    assert _distance_to_polylines(np.array([c.p_W for c in plan.contacts]), truth).max() < 0.001


def test_the_pad_is_oriented_by_the_face_over_its_own_size():
    """On a flat face under depth noise like a D435's (0.5 mm, 1 mm steps), the pads lie within
    0.47° of it at the median over two shapes and two noise draws (over the view-sized 41 px
    window, 0.52–0.89° each)."""
    tilts = []
    for shape in ("line", "Y"):
        for seed in (0, 1):
            plan = plan_contacts(draw(SHAPES[shape][0]), plane_depth(seed=seed), K, X_WC, PARAMS)
            tilts += [np.rad2deg(np.arccos(np.clip(c.R_W[:, 2] @ [0, 0, -1], -1, 1)))
                      for c in plan.contacts]
    assert np.median(tilts) < 0.47


def test_a_window_two_fifths_over_the_floor_fits_the_top_face():
    """Pad-sized windows 8 px inside a part's edge, the floor 10 mm down filling two fifths
    of each: every normal within 3° of the top face's (comparing the candidate planes through
    three points before refitting them picked a ramp through both, 29° off, at one of them)."""
    mask = draw(SHAPES["line"][0])
    depth = plane_depth()
    depth[385:] += 0.010
    pixels = np.array([[377, col] for col in range(300, 1000, 10)])
    n_W = lift_pixels(pixels, depth, K, X_WC, exclude=mask, params=PARAMS, window_px=61).n_W
    assert np.rad2deg(np.arccos(np.clip(n_W[:, 2], -1, 1))).max() < 3.0


def test_missing_depth_is_bridged_by_plane_fits():
    depth = plane_depth()
    mask = draw(SHAPES["curve"][0])
    depth[mask] = np.nan                                     # no depth inside the crack
    holes = np.random.default_rng(3).random(depth.shape) < 0.3
    depth[holes] = np.nan
    depth[300:420, 500:620] = np.nan                         # a big hole on the crack
    plan = plan_contacts(mask, depth, K, X_WC, PARAMS)
    truth = [lift_exact(np.asarray(CURVE, float))]
    assert _distance_to_polylines(np.array([c.p_W for c in plan.contacts]), truth).max() < 0.001


def test_empty_mask_gives_an_empty_plan_and_a_message():
    plan = plan_contacts(np.zeros((H, W), bool), plane_depth(), K, X_WC, PARAMS)
    assert plan.contacts == [] and plan.edges == {} and plan.message == EMPTY_MASK_MESSAGE


def test_all_missing_depth_is_a_clear_error():
    with pytest.raises(DepthError, match="depth_m: no valid depth"):
        plan_contacts(draw(SHAPES["line"][0]), np.full((H, W), np.nan, np.float32), K, X_WC,
                      PARAMS)
    with pytest.raises(DepthError, match="depth_m: shape"):
        plan_contacts(draw(SHAPES["line"][0]), np.zeros((10, 10), np.float32), K, X_WC, PARAMS)


def test_short_spurs_are_pruned_but_real_branches_stay():
    line = [[400, 360], [800, 360]]
    spur = [[600, 360], [600, 364]]          # ~1.4 mm: a thinning artefact
    branch = [[600, 360], [600, 300]]        # ~21 mm: a real branch
    plan = plan_contacts(draw([line, spur]), plane_depth(), K, X_WC, PARAMS)
    assert len(plan.edges) == 1
    plan = plan_contacts(draw([line, branch]), plane_depth(), K, X_WC, PARAMS)
    assert len(plan.edges) == 3


def test_select_along_keeps_steps_below_the_spacing_and_ends_at_the_end():
    points = np.column_stack([np.linspace(0, 0.1, 500), np.zeros(500), np.zeros(500)])
    chosen = select_along(points, 0.0112)
    assert chosen[0] == 0 and chosen[-1] == 499
    steps = np.diff(points[chosen, 0])
    assert steps.max() < 0.0112 and steps[:-1].min() > 0.0110


def test_skeleton_graph_of_a_ring_is_one_loop_edge():
    mask = draw(SHAPES["loop"][0])
    graph = skeleton_graph(thin(mask))
    assert len(graph.edges) == 1 and graph.is_loop(0)
    assert graph.end_points == [] and graph.branch_points == []


def test_planner_system_plans_once_per_capture():
    mask = draw(SHAPES["line"][0])
    planner = ContactPlanner(W, H, K, PARAMS)
    context = planner.CreateDefaultContext()
    depth = ImageDepth32F(W, H)
    depth.mutable_data[:, :, 0] = plane_depth()
    planner.GetInputPort("depth_image").FixValue(context, depth)
    planner.GetInputPort("X_WC").FixValue(context, X_WC)
    segmentation = planner.GetInputPort("segmentation")
    segmentation.FixValue(context, VisualSegmentation(mask.astype(np.float32), mask, 0.0))
    simulator = Simulator(planner, context)
    simulator.AdvanceTo(0.1)
    plan = planner.GetOutputPort("contact_plan").Eval(context)
    assert planner.plan_count(context) == 1 and len(plan.contacts) > 0
    segmentation.FixValue(context, VisualSegmentation(mask.astype(np.float32), mask, 0.1))
    simulator.AdvanceTo(0.2)
    assert planner.plan_count(context) == 2


def test_plan_picture_marks_key_points_red_and_contacts_green(tmp_path):
    from drake_crack.planning.picture import write_plan_overlay

    mask = draw(SHAPES["Y"][0])
    plan = plan_contacts(mask, plane_depth(), K, X_WC, PARAMS)
    rgb = np.full((H, W, 3), 128, np.uint8)
    path = write_plan_overlay(tmp_path / "plan.png", rgb, mask, plan, K, X_WC)
    image = cv2.imread(str(path))
    for (row, col), _ in plan.key_points:
        assert tuple(image[row, col]) == (0, 0, 255)
    interior = [c for c in plan.contacts if c.kind == "interior"][0]
    b, g, r = image[interior.pixel_rc].astype(int)
    assert g > 200 and r < 80 and b < 80


def test_the_scenario_planner_settings_reach_the_plan():
    params = load_scenario(data="planner: {spacing_fraction: 0.5, normal_window_px: 31}").planner
    assert spacing_m(params) == pytest.approx(0.5 * 0.014)
    plan = plan_contacts(draw(SHAPES["line"][0]), plane_depth(), K, X_WC, params)
    steps = np.linalg.norm(np.diff(np.array([c.p_W for c in plan.contacts_on(0)]), axis=0), axis=1)
    assert steps.max() < 0.007


def _top_at(height_m: float):
    """Per pixel, the depth and the world point where its ray meets the plane z = height_m."""
    v, u = np.mgrid[0:H, 0:W]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    d_W = rays @ X_WC.rotation().matrix().T
    t = -(X_WC.translation()[2] - height_m) / d_W[..., 2]
    return t, X_WC.translation() + d_W * t[..., None]


def test_top_face_outline_is_the_part_rectangle_under_the_cracks():
    """A 120 × 80 mm box, 12 mm high, yawed 15°, on a table: the outline from depth alone lies
    within a pixel's footprint of its true sides; the cracks' own depth (into the gap) is
    not taken for the top's level."""
    from drake_crack.planning.part_outline import distance_to_outline

    table = plane_depth(noise_m=0.0)
    t_top, p_top = _top_at(0.012)
    yaw = np.radians(15)
    R = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
    local = (p_top[..., :2] - [0.45, 0.0]) @ R.T
    on_box = (np.abs(local[..., 0]) <= 0.06) & (np.abs(local[..., 1]) <= 0.04)
    mask = draw([[[560, 300], [720, 420]]], width=6) & on_box
    depth = np.where(on_box, t_top, table).astype(np.float32)
    depth[mask] += 0.004                                 # the camera sees into the gap
    depth = depth + np.random.default_rng(1).normal(0, 0.0005, depth.shape).astype(np.float32)
    outline = top_face_outline_W(mask, depth, K, X_WC)
    assert outline.shape == (4, 3)
    assert outline[:, 2] == pytest.approx(0.012, abs=0.001)
    c, s = np.cos(yaw), np.sin(yaw)
    true = np.array([[0.45, 0.0]]) + np.array([[0.06, 0.04], [-0.06, 0.04], [-0.06, -0.04],
                                               [0.06, -0.04]]) @ np.array([[c, s], [-s, c]])
    gap, _ = distance_to_outline(np.column_stack([true, np.zeros(4)]), outline)
    assert gap.max() <= 0.001
    assert len(top_face_outline_W(np.zeros((H, W), bool), depth, K, X_WC)) == 0


def _cut(mask, columns):
    mask = mask.copy()
    for c0, width in columns:
        mask[:, c0:c0 + width] = False
    return mask


def test_a_crack_cut_into_fragments_is_planned_as_one_chain():
    """A straight crack cut by gaps of 2 px and 1 px (the mask threshold) is one chain with
    the contacts of the uncut crack; without joining it is three edges whose ends pile up."""
    whole = draw(SHAPES["line"][0])
    cut = _cut(whole, [(533, 2), (667, 1)])
    depth = plane_depth()
    uncut_plan = plan_contacts(whole, depth, K, X_WC, PARAMS)
    plan = plan_contacts(cut, depth, K, X_WC, PARAMS)
    assert plan.joins == 2 and len(plan.edges) == 1, plan.message
    assert len(plan.contacts) == len(uncut_plan.contacts)
    on = np.array([c.p_W for c in plan.contacts_on(0)])
    assert np.linalg.norm(np.diff(on, axis=0), axis=1).max() < spacing_m(PARAMS)
    assert footprint_coverage(plan) >= 0.99
    apart = plan_contacts(cut, depth, K, X_WC, PlannerConfig(join_gap_mm=0.1))
    assert apart.joins == 0 and len(apart.edges) == 3
    assert len(apart.contacts) > len(plan.contacts)


def test_parallel_cracks_3_mm_apart_stay_two():
    # 3 mm at the camera's 0.33 m is 8.4 px; the ends face each other across, not along.
    mask = draw([[[400, 356], [800, 356]], [[400, 364], [800, 364]]], width=3)
    plan = plan_contacts(mask, plane_depth(), K, X_WC, PARAMS)
    assert plan.joins == 0 and len(plan.edges) == 2, plan.message


def test_fragments_are_not_joined_across_the_part_edge():
    """Two collinear fragments 2 mm apart: joined on the part's top face; not where the gap
    spans the part's edge (one fragment on the table beyond it)."""
    table = plane_depth(noise_m=0.0)
    t_top, p_top = _top_at(0.012)
    rng = np.random.default_rng(2)

    def plan_with_edge_at(edge_u: int):
        # The box's top ends at the world x that column edge_u sees on it.
        on_box = (p_top[..., 0] <= p_top[360, edge_u, 0]) & (np.abs(p_top[..., 1]) < 0.05)
        depth = np.where(on_box, t_top, table) + rng.normal(0, 0.0005, table.shape)
        mask = draw([[[400, 360], [600, 360]], [[606, 360], [800, 360]]], width=4)
        mask &= on_box | (np.arange(W)[None, :] > edge_u + 2)
        return plan_contacts(mask, depth.astype(np.float32), K, X_WC, PARAMS)

    on_top = plan_with_edge_at(1000)
    assert on_top.joins == 1 and len(on_top.edges) == 1, on_top.message
    across = plan_with_edge_at(602)
    assert across.joins == 0, across.message


def test_fragments_cut_askew_join_within_the_offset():
    """A short gap cut slightly askew is mostly sideways (here 6 px along, 5 px across at
    ~0.36 mm a pixel: 40° off the fragments' direction): joined when the ends pass within
    ``join_offset_mm`` of each other's line, not by the angle alone."""
    mask = draw([[[400, 356], [600, 356]], [[606, 361], [800, 361]]], width=3)
    depth = plane_depth()
    askew = plan_contacts(mask, depth, K, X_WC, replace(PARAMS, join_offset_mm=2.0))
    assert askew.joins == 1 and len(askew.edges) == 1, askew.message
    by_angle = plan_contacts(mask, depth, K, X_WC, replace(PARAMS, join_offset_mm=0.0))
    assert by_angle.joins == 0 and len(by_angle.edges) == 2, by_angle.message


@pytest.mark.parametrize("width_mm", [6.0, 9.0])
def test_a_wide_gap_gets_contacts_whose_views_hold_both_walls(width_mm):
    """Wide gaps (issue 25): a 6 mm gap runs along the view's long side with both walls inside
    its short side; a 9 mm one (past ``wide_gap_share`` of the short side) is touched with the
    view turned across it, both walls inside the long side, contacts spaced by the short side."""
    from drake_crack.station.gelsight import GELSIGHT

    half_px = width_mm / 2 / (0.33 * 1000 / K[0, 0])      # at the camera's 0.33 m
    mask = np.zeros((H, W), bool)
    mask[int(round(360 - half_px)):int(round(360 + half_px)), 400:800] = True
    plan = plan_contacts(mask, plane_depth(), K, X_WC, PARAMS)
    walls_W = [lift_exact(np.array([[400.0, 360 + s * half_px], [800.0, 360 + s * half_px]]))
               for s in (-1, 1)]
    along_W = walls_W[0][1] - walls_W[0][0]
    along_W /= np.linalg.norm(along_W)
    wide = width_mm > PARAMS.wide_gap_share * GELSIGHT.view_height_m * 1e3
    assert plan.wide_edges == ({0} if wide else set())
    # The view's side along the crack, and the one across it that must hold both walls.
    along, across = (1, 0) if wide else (0, 1)
    half_view_m = (GELSIGHT.view_width_m if wide else GELSIGHT.view_height_m) / 2
    for contact in plan.contacts:
        assert abs(contact.R_W[:, along] @ along_W) > np.cos(np.radians(10))
        for wall in walls_W:
            across_m = (wall[0] - contact.p_W) @ contact.R_W[:, across]
            assert width_mm / 2e3 - 0.001 < abs(across_m) < half_view_m - 0.001
    p_W = np.array(sorted((c.p_W for c in plan.contacts), key=lambda p: p @ along_W))
    assert np.diff(p_W @ along_W).max() <= spacing_m(PARAMS, wide) + 1e-9
    assert len(plan.contacts) >= 3


@pytest.mark.parametrize("turn_deg", [45, 60])
def test_a_wide_cracks_bend_is_held_however_the_calibration_moves_the_plan(turn_deg):
    """An 8 mm crack bent by 45 and 60° (issue 25): every wall point away from the two ends lies
    inside some view when the whole plan is moved ``wide_wall_margin_mm`` in any of 16
    directions, as the hand-eye error moves it. Spaced by the short side alone (and turned
    towards the nearest contact) the outer wall at the bend falls out of every view: 5.6 and
    8.6 % of the wall points under the worst move."""
    from drake_crack.station.gelsight import GELSIGHT

    width_px = int(round(0.008 / (0.33 / K[0, 0])))
    turn = np.radians(turn_deg)
    corner = np.array([640.0, 360.0])
    ends = [corner - [120.0, 0.0], corner + 120.0 * np.array([np.cos(turn), np.sin(turn)])]
    drawn = np.zeros((H, W), np.uint8)
    cv2.polylines(drawn, [np.array([ends[0], corner, ends[1]], np.int32)], False, 1, width_px)
    mask = drawn > 0
    plan = plan_contacts(mask, plane_depth(), K, X_WC, PARAMS)
    assert plan.wide_edges == {0}
    boundary = mask & ~cv2.erode(drawn, np.ones((3, 3), np.uint8)).astype(bool)
    uv = np.argwhere(boundary)[:, ::-1].astype(float)
    away = np.min([np.linalg.norm(uv - e, axis=1) for e in ends], axis=0) > width_px / 2 + 25
    walls_W = lift_exact(uv[away])
    for angle in np.linspace(0.0, 2 * np.pi, 16, endpoint=False):
        moved_W = walls_W + PARAMS.wide_wall_margin_mm / 1e3 * np.array(
            [np.cos(angle), np.sin(angle), 0.0])
        held = np.zeros(len(moved_W), bool)
        for c in plan.contacts:
            d = moved_W - c.p_W
            held |= ((np.abs(d @ c.R_W[:, 0]) <= GELSIGHT.view_width_m / 2)
                     & (np.abs(d @ c.R_W[:, 1]) <= GELSIGHT.view_height_m / 2))
        assert held.all(), (angle, (~held).mean())


def test_a_contact_over_a_wide_gap_the_mask_covers_in_part_rests_on_the_rims():
    """A 6 mm gap whose depth reads 8 mm down, the visual mask over its middle 2 mm only: a
    position window (7 mm) over the gap holds mostly the gap's depth, the pad's view (14 mm)
    mostly the top face; every contact is planned on the top face, not down the gap. (With the
    depth's gaps planned on, the mask would cover the gap: they are left out here.)"""
    params = replace(PARAMS, depth_gaps=False)
    px_per_mm = K[0, 0] / (0.33 * 1000)
    depth = plane_depth()
    rows = slice(int(round(360 - 3 * px_per_mm)), int(round(360 + 3 * px_per_mm)))
    depth[rows, 380:820] += 0.008
    mask = np.zeros((H, W), bool)
    mask[int(round(360 - px_per_mm)):int(round(360 + px_per_mm)), 400:800] = True
    plan = plan_contacts(mask, depth, K, X_WC, params)
    assert len(plan.contacts) >= 3
    assert plan.lifted_over_view
    for contact in plan.contacts:
        assert abs(contact.p_W[2]) < 0.001, contact.p_W
    flat = plan_contacts(mask, plane_depth(), K, X_WC, params)
    assert not flat.lifted_over_view


def _box_with_gaps(gaps_px: list[tuple[int, int, int, int]], drop_m: float = 0.012):
    """Depth (m) of a 120 × 80 mm box 12 mm high on the table, the camera's 0.5 mm noise, with
    ``drop_m`` deeper depth over each (row0, row1, col0, col1) gap."""
    table = plane_depth(noise_m=0.0)
    t_top, p_top = _top_at(0.012)
    on_box = (np.abs(p_top[..., 0] - 0.45) <= 0.06) & (np.abs(p_top[..., 1]) <= 0.04)
    depth = np.where(on_box, t_top, table)
    for r0, r1, c0, c1 in gaps_px:
        depth[r0:r1, c0:c1] += drop_m
    noise = np.random.default_rng(2).normal(0, 0.0005, depth.shape)
    return (depth + noise).astype(np.float32)


PX_PER_MM = K[0, 0] / (0.321 * 1000)                 # on the box's top, 0.321 m away
HALF_8MM = int(round(4 * PX_PER_MM))
GAP_8MM = (360 - HALF_8MM, 360 + HALF_8MM, 560, 560 + int(round(60 * PX_PER_MM)))


def _rows_cols(box) -> np.ndarray:
    r0, r1, c0, c1 = box
    mask = np.zeros((H, W), bool)
    mask[r0:r1, c0:c1] = True
    return mask


def _gaps_of(mask, depth, params=PARAMS):
    outline = top_face_outline_W(mask, depth, K, X_WC, params)
    return find_depth_gaps(mask, depth, K, X_WC, outline, params), outline


def test_the_depth_finds_an_open_gap_beside_the_visual_mask():
    """An 8 mm gap 60 mm long whose depth reads the table 12 mm down, the visual mask over its
    first 10 mm: the gap is found (over 0.8 of it, nothing outside it); a 2 mm gap (under
    ``depth_gap_min_width_mm``) and one within the outline's band are not; a flat part, a
    missing outline and ``depth_gaps`` off give none."""
    narrow = (420, 420 + int(round(2 * PX_PER_MM)), 560, 700)
    left_px = K[0, 2] - 0.06 / 0.321 * K[0, 0]            # the box's left side
    near_edge = (280, 280 + 2 * HALF_8MM, int(left_px) + 2, int(left_px + 4 * PX_PER_MM))
    depth = _box_with_gaps([GAP_8MM, narrow, near_edge])
    mask = _rows_cols((357, 363, GAP_8MM[2], GAP_8MM[2] + int(round(10 * PX_PER_MM))))
    found, outline = _gaps_of(mask, depth)
    strip = _rows_cols(GAP_8MM)
    assert (found.added & strip).sum() > 0.8 * (strip & ~mask).sum()
    assert not (found.added & (~strip | mask)).any()
    assert found.added.any()
    for box in (narrow, near_edge):                  # not added, nor left out of the lifting
        assert not (found.added | found.off_face)[_rows_cols(box)].any()
    assert found.off_face[strip].mean() > 0.9
    assert not _gaps_of(mask, _box_with_gaps([]))[0].added.any()
    assert not find_depth_gaps(mask, depth, K, X_WC, np.zeros((0, 3)), PARAMS).added.any()
    assert not _gaps_of(mask, depth, replace(PARAMS, depth_gaps=False))[0].added.any()


def test_a_mask_along_the_middle_of_a_wide_gap_still_finds_the_face():
    """The visual mask a 2 mm line along the middle of the 8 mm gap, 20 mm in: its ring lies
    mostly down the gap, yet the face's level is the top's and the gap is found."""
    depth = _box_with_gaps([GAP_8MM])
    c0 = GAP_8MM[2] + int(round(20 * PX_PER_MM))
    mask = _rows_cols((357, 363, c0, c0 + int(round(10 * PX_PER_MM))))
    found, outline = _gaps_of(mask, depth)
    assert outline[:, 2] == pytest.approx(0.012, abs=0.001)
    assert (found.added & _rows_cols(GAP_8MM)).sum() > 0.8 * (_rows_cols(GAP_8MM) & ~mask).sum()


def test_a_gap_floor_seen_in_patches_is_one_gap_and_a_part_inside_a_loop_stays_part():
    """Missing depth over every sixth column of the gap (the stereo leaves holes down it) does
    not break the gap up; a loop of 8 mm gap round a 24 mm square of part leaves the part out
    (only holes near the gap are filled)."""
    depth = _box_with_gaps([GAP_8MM])
    r0, r1, c0, c1 = GAP_8MM
    depth[r0:r1, c0:c1:6] = np.nan
    mask = _rows_cols((357, 363, c0, c0 + int(round(10 * PX_PER_MM))))
    found, _ = _gaps_of(mask, depth)
    assert (found.added & _rows_cols(GAP_8MM)).sum() > 0.8 * (_rows_cols(GAP_8MM) & ~mask).sum()
    side, island = int(round(8 * PX_PER_MM)), int(round(24 * PX_PER_MM))
    top, left = 260, 560
    outer = (top, top + island + 2 * side, left, left + island + 2 * side)
    loop = [(outer[0], outer[0] + side, outer[2], outer[3]),
            (outer[1] - side, outer[1], outer[2], outer[3]),
            (outer[0], outer[1], outer[2], outer[2] + side),
            (outer[0], outer[1], outer[3] - side, outer[3])]
    depth = _box_with_gaps(loop)
    found, _ = _gaps_of(_rows_cols((top + 3, top + 6, left + side, left + 2 * side)), depth)
    part = _rows_cols((top + side, top + side + island, left + side, left + side + island))
    assert found.added.any() and found.added[part].mean() < 0.1


def test_an_open_gap_the_visual_mask_misses_is_planned_from_the_depth():
    """The 8 mm gap with the visual mask over its first 10 mm: the plan's edge runs its whole
    length, touched as a wide gap, every contact on the top face, the depth's part drawn orange
    in the plan's picture; with ``depth_gaps`` off the plan is the mask's."""
    depth = _box_with_gaps([GAP_8MM])
    mask = _rows_cols((357, 363, GAP_8MM[2], GAP_8MM[2] + int(round(10 * PX_PER_MM))))
    plan = plan_contacts(mask, depth, K, X_WC, PARAMS)
    assert len(plan.edges) == 1 and plan.wide_edges == {0}
    assert np.array_equal(plan.depth_gaps, _gaps_of(mask, depth)[0].added)
    x_W = plan.edges[0][:, 0]
    assert x_W.max() - x_W.min() > 0.050             # its skeleton: 60 mm less half a width each end
    for contact in plan.contacts:
        assert contact.p_W[2] == pytest.approx(0.012, abs=0.001)
    picture = plan_overlay(np.full((H, W, 3), 128, np.uint8), mask, plan, K, X_WC)
    row, col = np.argwhere(plan.depth_gaps & ~plan.skeleton)[0]
    b, g, r = picture[row, col].astype(int)                   # tinted orange, not blue
    assert r > b + 40
    off = plan_contacts(mask, depth, K, X_WC, replace(PARAMS, depth_gaps=False))
    assert not off.depth_gaps.any() and not off.wide_edges
    x_W = off.edges[0][:, 0]
    assert x_W.max() - x_W.min() < 0.012


def test_depth_down_a_gaps_sloping_sides_is_not_fitted_for_the_contacts():
    """An 8 mm gap whose sides fall 2.5 mm over 3 mm before its floor (too shallow to be gap,
    deeper than the lifting's inlier band): the contacts still lie on the top face, within
    0.3 mm, because the depth below the face is left out of the planes they are lifted onto."""
    side = int(round(3 * PX_PER_MM))
    r0, r1, c0, c1 = GAP_8MM
    depth = _box_with_gaps([(r0 - side, r0, c0, c1), (r1, r1 + side, c0, c1)], drop_m=0.0025)
    depth[r0:r1, c0:c1] += 0.012
    mask = _rows_cols((357, 363, c0, c0 + int(round(10 * PX_PER_MM))))
    plan = plan_contacts(mask, depth, K, X_WC, PARAMS)
    assert plan.wide_edges and len(plan.contacts) >= 3
    for contact in plan.contacts:
        assert contact.p_W[2] == pytest.approx(0.012, abs=0.0003)
