import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from drake_crack.station.gelsight import GELSIGHT, webcam_K
from drake_crack.tactile.reconstruction import drop_contradicted_regions, reconstruct_touch
from drake_crack.tactile.rejection import RejectionParams, judge_edges
from drake_crack.station.gelsight_image import TactileRenderParams, TactileRenderer


def _gap_mask(offset_m: float, width_m: float, angle_rad: float) -> np.ndarray:
    """Pixels of a straight gap on the gel plane: its centreline at ``offset_m`` from the
    optical axis, at ``angle_rad`` to the image's x axis."""
    K = webcam_K()
    v, u = np.mgrid[0:GELSIGHT.image_height_px, 0:GELSIGHT.image_width_px]
    x = (u - K[0, 2]) / K[0, 0] * GELSIGHT.Z_c_m
    y = (v - K[1, 2]) / K[1, 1] * GELSIGHT.Z_c_m
    across = -np.sin(angle_rad) * x + np.cos(angle_rad) * y
    return np.abs(across - offset_m) <= width_m / 2


def test_straight_gap_reconstructs_to_its_world_line_and_width():
    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi) @ RotationMatrix.MakeZRotation(0.4),
                          [0.45, 0.02, 0.07])
    X_EC = GELSIGHT.X_GC
    offset, width, angle = 0.0015, 0.0012, 0.3
    touch = reconstruct_touch(_gap_mask(offset, width, angle), X_WE, X_EC)
    # The true line in the webcam frame, on the gel plane, then in the world.
    X_WC = X_WE @ X_EC
    direction_C = np.array([np.cos(angle), np.sin(angle), 0.0])
    normal_C = np.array([-np.sin(angle), np.cos(angle), 0.0])
    point_W = X_WC.multiply(normal_C * offset + [0, 0, GELSIGHT.Z_c_m])
    direction_W = X_WC.rotation().multiply(direction_C)
    rel = touch.centreline_W - point_W
    distance = np.linalg.norm(rel - np.outer(rel @ direction_W, direction_W), axis=1)
    interior = np.abs(rel @ direction_W) < 0.004          # away from the view's ends
    assert distance[interior].max() <= 1e-4
    assert np.median(touch.width_m[interior]) == pytest.approx(width, abs=1e-4)
    assert len(touch.outline_W) > 0


def test_empty_mask_reconstructs_to_nothing():
    touch = reconstruct_touch(np.zeros((480, 640), bool), RigidTransform(), GELSIGHT.X_GC)
    assert touch.centreline_W.shape == (0, 3) and touch.width_m.shape == (0,)


def test_rejection_rules_on_hand_made_touches():
    empty, crack = 0.001, 0.2
    verdicts = judge_edges({
        0: [crack] * 6,                              # a real crack
        1: [empty] * 4,                              # a long painted fake
        2: [empty, empty],                           # a short fake: the paper keeps it
        3: [crack, empty],                           # one of two empty: kept
        4: [crack] * 5 + [empty] * 3,                # more than two empty: the paper rejects
        5: [],                                       # never touched
    }, RejectionParams())
    assert not verdicts[0].rejected and verdicts[1].rejected and verdicts[1].rule == "paper"
    assert verdicts[2].rejected and not verdicts[2].rejected_paper
    assert verdicts[2].rule == "empty_share"
    assert not verdicts[3].rejected
    assert verdicts[4].rejected_paper and verdicts[4].rejected
    assert not verdicts[5].rejected and verdicts[5].rule == "untouched"


def test_flat_press_gives_a_flat_image_and_a_gap_shows_edges():
    renderer = TactileRenderer(TactileRenderParams(noise_sigma=0.0, texture_m=0.0))
    flat = np.full((480, 640), 0.0004, np.float32)        # a painted fake: the gel is flat
    untouched = renderer.render(np.zeros_like(flat)).astype(float)
    assert np.abs(renderer.render(flat).astype(float) - untouched).max() <= 2.0
    gap = flat.copy()
    gap[:, 300:340] = 0.0                                 # a real gap: no contact over it
    image = renderer.render(gap).astype(float)
    difference = np.abs(image - untouched).max(axis=2)
    assert difference[:, 280:300].max() > 30 and difference[:, 100:200].max() <= 2.0


def test_press_depth_correction_puts_the_reconstruction_on_the_pressed_surface():
    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    force = 6.0
    depth = GELSIGHT.press_depth_m(force)
    assert depth == pytest.approx(force / GELSIGHT.gel_stiffness_N_per_m)
    paper = reconstruct_touch(_gap_mask(0.002, 0.001, 0.0), X_WE, GELSIGHT.X_GC)
    ours = reconstruct_touch(_gap_mask(0.002, 0.001, 0.0), X_WE, GELSIGHT.X_GC,
                             press_force_N=force)
    # The webcam looks down (flange z = −world z): the pressed surface is ``depth`` higher.
    gel_z = (X_WE @ GELSIGHT.X_GC).translation()[2] - GELSIGHT.Z_c_m
    assert np.median(paper.centreline_W[:, 2]) == pytest.approx(gel_z, abs=1e-9)
    assert np.median(ours.centreline_W[:, 2]) == pytest.approx(gel_z + depth, abs=1e-9)
    assert GELSIGHT.press_depth_m(-3.0) == 0.0


def test_refined_mask_drops_only_the_rejected_edges_pixels():
    from drake_crack.tactile.rejection import refine_mask

    class Plan:
        edge_pixels = {0: np.array([[10, c] for c in range(5, 40)]),
                       1: np.array([[30, c] for c in range(5, 40)])}

    mask = np.zeros((50, 50), bool)
    mask[8:13, 3:42] = True
    mask[28:33, 3:42] = True
    refined = refine_mask(mask, Plan(), {1})
    assert refined[8:13].sum() == mask[8:13].sum() and refined[28:33].sum() == 0
    assert (refine_mask(mask, Plan(), set()) == mask).all()


def test_a_felt_region_far_from_the_checked_edge_is_left_out():
    """A pad over the part's edge may show that edge as crack-like; only the region near the
    visual edge the touch was sent to check is that crack."""
    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_EC = GELSIGHT.X_GC
    crack = _gap_mask(0.0, 0.001, 0.0)
    part_edge = _gap_mask(0.0045, 0.0005, 0.0)       # 4.5 mm to the side
    both = reconstruct_touch(crack | part_edge, X_WE, X_EC)
    X_WC = X_WE @ X_EC
    edge_W = np.array([X_WC.multiply([x, 0.0005, GELSIGHT.Z_c_m])   # the visual edge, 0.5 mm off
                       for x in np.linspace(-0.007, 0.007, 30)])
    kept = reconstruct_touch(crack | part_edge, X_WE, X_EC, near_W=edge_W, association_m=0.003)
    only_crack = reconstruct_touch(crack, X_WE, X_EC)
    assert len(both.outline_W) > len(only_crack.outline_W)
    np.testing.assert_allclose(kept.outline_W, only_crack.outline_W)


def _gap_distance_to_outline(touch, X_WC, offset, width, angle):
    """Each outline point's distance (m) to the nearest wall line of a straight gap."""
    normal_C = np.array([-np.sin(angle), np.cos(angle), 0.0])
    normal_W = X_WC.rotation().multiply(normal_C)
    across = (touch.outline_W - X_WC.multiply([0.0, 0.0, GELSIGHT.Z_c_m])) @ normal_W
    return np.abs(np.abs(across - offset) - width / 2)


def test_where_the_view_cuts_a_crack_the_cut_is_not_its_outline():
    """A 2.4 mm crack crossing the whole view: the view's border cuts it at both ends; those cut
    lines lie up to half its width from the walls and must not count as outline."""
    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_EC = GELSIGHT.X_GC
    offset, width, angle = 0.0, 0.0024, 0.2
    touch = reconstruct_touch(_gap_mask(offset, width, angle), X_WE, X_EC)
    pixel_m = GELSIGHT.view_width_m / GELSIGHT.image_width_px
    gap = _gap_distance_to_outline(touch, X_WE @ X_EC, offset, width, angle)
    assert gap.max() <= 1.5 * pixel_m
    assert len(touch.outline_W) >= 1.9 * GELSIGHT.image_width_px   # both walls, across the view


def test_a_felt_band_along_the_part_outline_is_left_out_a_crack_into_it_is_kept():
    """The gel wrapping round the part's edge shows a band parallel to the edge; a crack running
    towards the edge does not run along it. The outline is as the camera saw it: 1.5 mm off the true edge."""
    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_EC = GELSIGHT.X_GC
    X_WC = X_WE @ X_EC
    band = _gap_mask(0.003, 0.002, 0.0)             # along the view's x, 3 mm to the side
    crack = _gap_mask(0.0, 0.001, np.pi / 2 - 0.3)  # towards it, ending 1 mm short of it
    K = webcam_K()
    rows = np.arange(GELSIGHT.image_height_px)[:, None]
    crack &= (rows - K[1, 2]) / K[1, 1] * GELSIGHT.Z_c_m < 0.001
    edge_W = X_WC.multiply([0.0, 0.003 + 0.0015, GELSIGHT.Z_c_m])
    # A big part whose +y side (in the webcam frame) runs along the band.
    side_W = X_WC.rotation().multiply([1.0, 0.0, 0.0])
    into_W = X_WC.rotation().multiply([0.0, -1.0, 0.0])
    corners = np.array([edge_W - 0.1 * side_W, edge_W + 0.1 * side_W,
                        edge_W + 0.1 * side_W + 0.2 * into_W, edge_W - 0.1 * side_W + 0.2 * into_W])
    kept = reconstruct_touch(band | crack, X_WE, X_EC, part_outline_W=corners)
    only_crack = reconstruct_touch(crack, X_WE, X_EC)
    band_alone = reconstruct_touch(band, X_WE, X_EC, part_outline_W=corners)
    assert len(band_alone.outline_W) == 0
    assert len(reconstruct_touch(band, X_WE, X_EC).outline_W) > 0
    np.testing.assert_allclose(kept.outline_W, only_crack.outline_W)
    # A band along the outline but far inside the part is a crack parallel to the edge: kept.
    far = corners + 0.006 * into_W
    assert len(reconstruct_touch(band, X_WE, X_EC, part_outline_W=far).outline_W) > 0


def _edge_scene(edge_row: int | None, crack_col: int | None = None, crack_along: bool = False):
    """A tactile picture of flat gel (grey) with straight rims drawn where walls are: the
    part's edge along the view's x at ``edge_row`` (the part above it), a crack across it at
    ``crack_col`` (ending at the edge) or along it (``crack_along``, 2 mm above the edge row);
    with the crack mask the network would give, and a blob it marks along the edge's rim."""
    import cv2

    h, w = GELSIGHT.image_height_px, GELSIGHT.image_width_px
    image = np.full((h, w, 3), 128, np.uint8)
    mask = np.zeros((h, w), bool)
    rim = dict(color=(200, 90, 200), thickness=10)
    if edge_row is not None:
        cv2.line(image, (0, edge_row), (w - 1, edge_row), **rim)
    if crack_col is not None:
        bottom = edge_row if edge_row is not None else h - 1
        for col in (crack_col - 23, crack_col + 23):           # a 1 mm crack: 46 px wide
            cv2.line(image, (col, 0), (col, bottom), **rim)
        mask[:bottom, crack_col - 20:crack_col + 21] = True
        if edge_row is not None:
            mask[edge_row - 10:edge_row + 4, crack_col + 20:crack_col + 120] = True   # the blob
    if crack_along:
        row = edge_row - 91 if edge_row is not None else h // 2
        for r in (row - 23, row + 23):
            cv2.line(image, (0, r), (w - 1, r), **rim)
        mask[row - 20:row + 21, :] = True
    return image, mask


def _outline_along_row(X_WC, row: float, off_m: float) -> np.ndarray:
    """A big part whose edge runs along the image row ``row`` (the part at smaller rows), as
    the camera saw it: ``off_m`` farther out than the true edge."""
    from drake_crack.tactile.reconstruction import pixels_to_webcam

    a, b = pixels_to_webcam(np.array([[row, 0.0], [row, 639.0]]))
    up = pixels_to_webcam(np.array([[row - 100.0, 0.0]]))[0] - a
    up /= np.linalg.norm(up)
    side = (b - a) / np.linalg.norm(b - a)
    a = a - off_m * up
    corners_C = np.array([a - 0.1 * side, a + 0.1 * side, a + 0.1 * side + 0.2 * up,
                          a - 0.1 * side + 0.2 * up])
    return np.array([X_WC.multiply(c) for c in corners_C])


def test_the_felt_part_edge_clips_what_the_network_marks_past_it_and_spares_cracks():
    from drake_crack.tactile.reconstruction import clip_beyond_edge, felt_part_edge

    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_WC = X_WE @ GELSIGHT.X_GC
    P = RejectionParams()
    wrap_px = P.edge_wrap_m / GELSIGHT.pixel_m

    def felt(image, mask, outline):
        return felt_part_edge(image, mask, X_WC, outline, P.edge_line_band_m,
                              P.edge_parallel_deg, P.edge_line_deviation,
                              P.edge_line_votes_fraction, P.edge_line_span, wrap_px)

    # A crack running off the part, 3 mm off the camera's outline: the blob along the edge
    # goes, the crack stays down to the wrap margin.
    image, mask = _edge_scene(edge_row=330, crack_col=300)
    outline = _outline_along_row(X_WC, 330, 0.003)
    edge = felt(image, mask, outline)
    assert edge is not None
    c, s, rho = edge
    assert abs(abs(s) - 1.0) < 1e-3 and abs(abs(rho) - 330) <= 8 and s * 100 - rho > 0
    clipped = clip_beyond_edge(mask, edge, wrap_px)
    assert not clipped[:, 330:].any()                              # nothing past the edge
    assert clipped[:330 - 30, 280:321].all()                       # the crack
    assert not clipped[330 - 10:, 321:].any()                      # the blob
    # Without an outline nearby, or with no straight rim, nothing is the edge.
    assert felt(image, mask, _outline_along_row(X_WC, 330, 0.02)) is None
    assert felt(np.full_like(image, 128), mask, outline) is None
    # A straight crack along the edge, 2 mm in: its walls are rims the mask runs along, so
    # the edge found is the part's, and the crack is kept.
    image, mask = _edge_scene(edge_row=420, crack_along=True)
    outline = _outline_along_row(X_WC, 420, 0.002)
    edge = felt(image, mask, outline)
    assert edge is not None and abs(abs(edge[2]) - 420) <= 8
    np.testing.assert_array_equal(clip_beyond_edge(mask, edge, wrap_px), mask)
    # The same crack with the edge out of view: no edge, the crack untouched.
    image, mask = _edge_scene(edge_row=None, crack_along=True)
    assert felt(image, mask, _outline_along_row(X_WC, 240 + 91, 0.002)) is None
    # A crack whose straight wall runs along the edge over only part of the view (it bends or
    # ends) is not the edge either, though the mask does not run along all of it.
    image[:, 320:] = 128
    mask[:, 250:] = False
    assert felt(image, mask, _outline_along_row(X_WC, 240 + 91, 0.002)) is None


def test_a_near_vertical_part_edge_is_one_rim():
    """Hough gives a near-vertical line as θ ≈ 0° and as θ ≈ 180° with ρ negated; both are the
    same rim, found whichever way it comes, at its place."""
    import cv2

    from drake_crack.tactile.reconstruction import felt_part_edge, pixels_to_webcam

    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_WC = X_WE @ GELSIGHT.X_GC
    P = RejectionParams()
    h, w = GELSIGHT.image_height_px, GELSIGHT.image_width_px
    for tilt_px in (0, 6, -6):                    # leaning either way across θ = 0
        image = np.full((h, w, 3), 128, np.uint8)
        cv2.line(image, (500 - tilt_px, 0), (500 + tilt_px, h - 1), (200, 90, 200), 10)
        a, b = pixels_to_webcam(np.array([[0.0, 500.0 - tilt_px], [h - 1.0, 500.0 + tilt_px]]))
        side = (b - a) / np.linalg.norm(b - a)
        left = pixels_to_webcam(np.array([[0.0, 400.0]]))[0] - a
        left -= side * (left @ side)
        left /= np.linalg.norm(left)
        a = a - 0.002 * left
        corners = np.array([X_WC.multiply(c) for c in (a - 0.1 * side, a + 0.1 * side,
                                                       a + 0.1 * side + 0.2 * left,
                                                       a - 0.1 * side + 0.2 * left)])
        edge = felt_part_edge(image, np.zeros((h, w), bool), X_WC, corners, P.edge_line_band_m,
                              P.edge_parallel_deg, P.edge_line_deviation,
                              P.edge_line_votes_fraction, P.edge_line_span, 23.0)
        assert edge is not None
        c, s, rho = edge
        # On the part's side (the left of the rim) the sign is positive; the rim at col ≈ 500.
        assert c * 100 + s * 240 - rho > 0
        assert abs((rho - s * 240) / c - 500) <= 8


def _pressed_at(X_WE_k: list[RigidTransform]) -> tuple:
    """TouchRecords of 6 N presses with the flange at each pose, touch k on contact k."""
    from drake_crack.motion.touch_log import TouchRecord

    return tuple(TouchRecord(
        index=k, target_id=k, edge=0, label="interior", reason="force_threshold", force_N=6.0,
        t_start_s=0, t_contact_s=0, t_end_s=0, wall_s=0, q=np.zeros(6),
        X_WE=X_WE.GetAsMatrix4(), X_WF_target=X_WE.GetAsMatrix4(),
        wrench_W=np.zeros(6), image=np.zeros((2, 2, 3), np.uint8), press_force_N=6.0)
        for k, X_WE in enumerate(X_WE_k))


def test_a_touch_that_felt_only_the_part_edge_counts_as_empty_in_the_system():
    """A painted fake ending at the part's edge: two touches feel nothing, the third (pad over
    the edge) shows the edge as a band. With the plan's part outline the edge is rejected by the
    paper's rule (three empty touches) and nothing is reconstructed; without it, it is kept."""
    from pydrake.common.value import AbstractValue

    from drake_crack.motion.touch_log import TouchLog
    from drake_crack.planning.contacts import Contact, ContactPlan
    from drake_crack.tactile.reconstructor import TactileReconstructor
    from drake_crack.tactile.segmenter import TactileResult, TactileResults
    from drake_crack.vision.segmenter import VisualSegmentation

    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_WC = X_WE @ GELSIGHT.X_GC
    side_W = X_WC.rotation().multiply([1.0, 0.0, 0.0])
    into_W = X_WC.rotation().multiply([0.0, -1.0, 0.0])
    edge_W = X_WC.multiply([0.0, 0.0045, GELSIGHT.Z_c_m])
    corners = np.array([edge_W - 0.1 * side_W, edge_W + 0.1 * side_W,
                        edge_W + 0.1 * side_W + 0.2 * into_W, edge_W - 0.1 * side_W + 0.2 * into_W])
    fake_W = np.array([X_WC.multiply([0.0, y, GELSIGHT.Z_c_m]) for y in (-0.02, 0.004)])
    contacts = [Contact(p_W=fake_W[0] + k * (fake_W[1] - fake_W[0]) / 2, R_W=np.eye(3), edge=0,
                        edges=(0,), pixel_rc=(0, k), kind="interior") for k in range(3)]
    empty = np.zeros((GELSIGHT.image_height_px, GELSIGHT.image_width_px), bool)
    masks = [empty, empty, _gap_mask(0.0035, 0.002, 0.0)]
    # Touches 12 mm apart along the fake, the last at the edge: no view overlaps another.
    X_WE_k = [RigidTransform((2 - k) * 0.012 * into_W) @ X_WE for k in range(3)]
    records = _pressed_at(X_WE_k)
    results = TactileResults(tuple(TactileResult(k, m, float(m.mean()))
                                   for k, m in enumerate(masks)))

    def report(outline):
        plan = ContactPlan(contacts=contacts, edges={0: fake_W},
                           edge_pixels={0: np.array([[0, 0], [0, 1], [0, 2]])},
                           part_outline_W=outline)
        system = TactileReconstructor()
        context = system.CreateDefaultContext()
        for name, value in [("contact_plan", plan), ("touch_log", TouchLog(records)),
                            ("tactile_results", results), ("X_EC", GELSIGHT.X_GC),
                            ("segmentation", VisualSegmentation(np.zeros((4, 4), np.float32),
                                                                np.zeros((4, 4), bool), 0.0))]:
            system.GetInputPort(name).FixValue(context, AbstractValue.Make(value))
        return system.GetOutputPort("tactile_report").Eval(context)

    with_outline = report(corners)
    assert with_outline.verdicts[0].rejected_paper and with_outline.rejected == {0}
    assert len(with_outline.reconstruction.outline_W) == 0
    without = report(np.zeros((0, 3)))
    assert not without.verdicts[0].rejected_paper and len(without.reconstruction.outline_W) > 0


def test_a_region_another_touch_pressed_and_did_not_feel_is_dropped():
    # Touch B is touch A moved 3.5 mm along the view's long side: 160 pixels at the gel.
    X_WA = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_WB = X_WA @ RigidTransform([0.0035, 0.0, 0.0])
    shift = round(0.0035 / GELSIGHT.view_width_m * GELSIGHT.image_width_px)
    a = np.zeros((GELSIGHT.image_height_px, GELSIGHT.image_width_px), bool)
    a[230:250] = True                          # the crack, felt by both
    b = a.copy()
    a[100:140, 400:460] = True                 # a blob in B's view too: B felt nothing there
    a[100:140, 20:80] = True                   # a blob B's view does not reach
    a[350:390, 420:480] = True                 # a blob B felt as well
    b[350:390, 420 - shift:480 - shift] = True
    kept_a, kept_b = drop_contradicted_regions([a, b], [X_WA, X_WB], [0.0, 0.0])
    assert not kept_a[100:140, 400:460].any()
    assert kept_a[100:140, 20:80].all() and kept_a[350:390, 420:480].all()
    assert kept_a[230:250].all() and (kept_b == b).all()
    # A touch alone keeps everything it felt.
    assert (drop_contradicted_regions([a], [X_WA], [0.0])[0] == a).all()


def test_the_report_leaves_out_what_a_second_press_on_the_same_place_did_not_feel():
    from drake_crack.motion.touch_log import TouchLog, TouchRecord
    from drake_crack.planning.contacts import Contact, ContactPlan
    from drake_crack.tactile.reconstructor import make_report
    from drake_crack.tactile.segmenter import TactileResult, TactileResults

    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_WC = X_WE @ GELSIGHT.X_GC
    edge_W = np.array([X_WC.multiply([x, 0.0, GELSIGHT.Z_c_m]) for x in (-0.005, 0.005)])
    contacts = [Contact(p_W=edge_W.mean(axis=0), R_W=np.eye(3), edge=0, edges=(0,),
                        pixel_rc=(0, 0), kind="interior")]
    plan = ContactPlan(contacts=contacts, edges={0: edge_W},
                       edge_pixels={0: np.array([[0, 0], [0, 1]])})
    records = tuple(TouchRecord(
        index=k, target_id=0, edge=0, label="interior", reason="force_threshold", force_N=6.0,
        t_start_s=0, t_contact_s=0, t_end_s=0, wall_s=0, q=np.zeros(6), X_WE=X_WE.GetAsMatrix4(),
        X_WF_target=X_WE.GetAsMatrix4(), wrench_W=np.zeros(6),
        image=np.zeros((2, 2, 3), np.uint8), press_force_N=6.0) for k in range(2))
    felt = _gap_mask(0.0, 0.001, 0.0)
    empty = np.zeros_like(felt)

    def report(masks):
        results = TactileResults(tuple(TactileResult(k, m, float(m.mean()))
                                       for k, m in enumerate(masks)))
        return make_report(plan, TouchLog(records), results, GELSIGHT.X_GC, None)

    assert report([felt, felt]).reconstruction.touches == 2
    contradicted = report([felt, empty])
    assert contradicted.reconstruction.touches == 0
    assert contradicted.verdicts[0].empty_touches == 2


def test_a_press_on_part_of_the_pad_indents_it_deeper_by_the_share_it_rests_on():
    """The calibrated stiffness is a whole-pad press's: on half the pad the same force goes
    twice as deep, never past the gel; a share outside (0, 1] is refused naming it.
    ``supported_share`` reads the share off the view (mask and one-wall regions alike), never
    under ``MIN_SUPPORTED_SHARE``."""
    from drake_crack.tactile.reconstruction import MIN_SUPPORTED_SHARE, supported_share

    whole = GELSIGHT.press_depth_m(6.0)
    assert GELSIGHT.press_depth_m(6.0, 0.5) == pytest.approx(2 * whole)
    assert GELSIGHT.press_depth_m(1e3, 0.5) == GELSIGHT.gel_thickness_m
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match=f"supported_share: must be in .*got {bad}"):
            GELSIGHT.press_depth_m(6.0, bad)
    half = np.zeros((480, 640), bool)
    half[:, 320:] = True
    assert supported_share(half) == pytest.approx(0.5)
    assert supported_share(np.zeros_like(half), half) == pytest.approx(0.5)
    assert supported_share(np.zeros_like(half)) == 1.0
    assert supported_share(np.ones_like(half)) == MIN_SUPPORTED_SHARE
    # A 6 mm gap across the view's middle: the pad's margins beyond its ends are the rims',
    # so the pad (14.5 mm that way) rests on 8.5 mm of it, not the view's 4.5 of 10.5.
    gap = np.abs(np.arange(480) - 239.5)[:, None] * GELSIGHT.pixel_m <= 0.003
    gap = np.broadcast_to(gap, (480, 640))
    assert supported_share(gap) == pytest.approx(8.5 / 14.5, abs=0.01)


def _part_beside(X_WC: RigidTransform, edge_y_m: float) -> np.ndarray:
    """A big part's outline (world corners) whose side runs along the view's x at
    ``edge_y_m`` (webcam frame), the part on the −y side."""
    edge_W = X_WC.multiply([0.0, edge_y_m, GELSIGHT.Z_c_m])
    side_W = X_WC.rotation().multiply([1.0, 0.0, 0.0])
    into_W = X_WC.rotation().multiply([0.0, -1.0, 0.0])
    return np.array([edge_W - 0.1 * side_W, edge_W + 0.1 * side_W,
                     edge_W + 0.1 * side_W + 0.2 * into_W, edge_W - 0.1 * side_W + 0.2 * into_W])


def test_flat_gel_beside_one_wall_on_the_part_is_a_gap_past_its_edge_it_is_not():
    """``one_wall_gaps`` keeps a one-wall region lying on the part farther than the band from
    its outline (a gap wider than the view); one reaching past the outline, or within the band,
    is the gel hanging past the part's edge. The reconstruction takes the kept region's wall,
    and no centreline or width from it (the gap's middle is out of view)."""
    from drake_crack.tactile.reconstruction import one_wall_gaps

    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_WC = X_WE @ GELSIGHT.X_GC
    K = webcam_K()
    rows = (np.arange(GELSIGHT.image_height_px)[:, None] - K[1, 2]) / K[1, 1] * GELSIGHT.Z_c_m
    free = np.broadcast_to(rows > 0.001, (GELSIGHT.image_height_px,
                                          GELSIGHT.image_width_px)).copy()
    band_m = RejectionParams().edge_band_m
    # The part's edge 2 cm past the view: the free gel is a gap's.
    on_part = _part_beside(X_WC, 0.02)
    np.testing.assert_array_equal(one_wall_gaps(free, X_WC, 0.0, on_part, band_m), free)
    # The edge 3 mm past the view, inside the band, or at the wall itself: the part's edge.
    for edge_y_m in (0.0052 + 0.003, 0.001):
        assert not one_wall_gaps(free, X_WC, 0.0, _part_beside(X_WC, edge_y_m), band_m).any()
    assert not one_wall_gaps(free, X_WC, 0.0, np.zeros((0, 3)), band_m).any()
    touch = reconstruct_touch(free, X_WE, GELSIGHT.X_GC, one_wall=free)
    assert len(touch.outline_W) > 0 and len(touch.centreline_W) == 0
    wall_C = np.array([X_WC.inverse().multiply(p) for p in touch.outline_W])
    assert np.all(np.abs(wall_C[:, 1] - 0.001) < 2 * GELSIGHT.pixel_m)


def test_a_touch_beside_one_wall_counts_as_felt_on_the_part_and_empty_past_its_edge():
    """Three touches along a visual edge that each show flat gel beside one wall and nothing the
    network marked: on the part, away from its outline, each is a gap one wall of which is out
    of view — felt (the edge kept), its wall reconstructed at the press's depth for the share
    of the pad on the part, no centreline or width from it; with the outline along that wall it is the part's edge —
    three empty touches, the edge rejected by the paper's rule, nothing reconstructed."""
    from drake_crack.motion.touch_log import TouchLog
    from drake_crack.planning.contacts import Contact, ContactPlan
    from drake_crack.tactile.reconstructor import make_report
    from drake_crack.tactile.segmenter import TactileResult, TactileResults

    X_WE = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
    X_WC = X_WE @ GELSIGHT.X_GC
    along_W = X_WC.rotation().multiply([1.0, 0.0, 0.0])
    X_WE_k = [RigidTransform(k * 0.012 * along_W) @ X_WE for k in range(3)]
    edge_W = np.array([X_WC.multiply([x, 0.001, GELSIGHT.Z_c_m]) for x in (-0.005, 0.029)])
    contacts = [Contact(p_W=X_WE_k[k].translation(), R_W=np.eye(3), edge=0, edges=(0,),
                        pixel_rc=(0, k), kind="interior") for k in range(3)]
    records = _pressed_at(X_WE_k)
    K = webcam_K()
    rows = (np.arange(GELSIGHT.image_height_px)[:, None] - K[1, 2]) / K[1, 1] * GELSIGHT.Z_c_m
    free = np.broadcast_to(rows > 0.001, (GELSIGHT.image_height_px,
                                          GELSIGHT.image_width_px)).copy()
    empty = np.zeros_like(free)
    results = TactileResults(tuple(TactileResult(k, empty, 0.0, free) for k in range(3)))

    def report(edge_y_m):
        plan = ContactPlan(contacts=contacts, edges={0: edge_W},
                           edge_pixels={0: np.array([[0, 0], [0, 1], [0, 2]])},
                           part_outline_W=_part_beside(X_WC, edge_y_m))
        return make_report(plan, TouchLog(records), results, GELSIGHT.X_GC, None)

    on_part = report(0.03)
    assert not on_part.verdicts[0].rejected_paper and on_part.verdicts[0].empty_touches == 0
    recon = on_part.reconstruction
    assert recon.touches == 3 and len(recon.outline_W) > 0 and len(recon.centreline_W) == 0
    # The wall at the surface the pad pressed, 57 % of the pad on it (8.25 of 14.5 mm across
    # the wall, the margins included): 1.75 times the whole pad's depth.
    share = 1.0 - (np.pad(free, round(GELSIGHT.pad_margin_m / GELSIGHT.pixel_m), mode="edge")
                   .mean())
    depth = GELSIGHT.press_depth_m(6.0, share)
    assert depth == pytest.approx(14.5 / 8.25 * GELSIGHT.press_depth_m(6.0), rel=0.01)
    gel_z = X_WC.translation()[2] - GELSIGHT.Z_c_m
    assert np.median(recon.outline_W[:, 2]) == pytest.approx(gel_z + depth, abs=1e-9)
    past_edge = report(0.001)
    assert past_edge.verdicts[0].rejected_paper and past_edge.verdicts[0].empty_touches == 3
    assert past_edge.reconstruction.touches == 0


def test_inside_the_outline_is_within_every_side():
    from drake_crack.planning.part_outline import inside_outline, segment_leaves_outline

    square = np.array([[0.0, 0.0, 0.1], [0.2, 0.0, 0.1], [0.2, 0.1, 0.1], [0.0, 0.1, 0.1]])
    points = np.array([[0.1, 0.05, 0.1], [0.25, 0.05, 0.1], [0.1, -0.01, 0.0], [0.0, 0.0, 0.1]])
    np.testing.assert_array_equal(inside_outline(points, square), [True, False, False, True])
    np.testing.assert_array_equal(inside_outline(points, square[::-1]), [True, False, False, True])
    assert not inside_outline(points, np.zeros((0, 3))).any()
    assert inside_outline(np.zeros((0, 3)), square).shape == (0,)
    assert segment_leaves_outline(points[0], points[1], square)
    assert not segment_leaves_outline(points[0], points[3], square)
    assert not segment_leaves_outline(points[0], points[1], np.zeros((0, 3)))
