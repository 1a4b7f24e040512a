"""Cracks as results (``drake_crack.tactile.cracks``) and their scores against the truth, on
hand-made touches of a straight gap of known width (exact tactile masks: noise off)."""

import json
import time

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from drake_crack.evaluation.metrics import crack_scores
from drake_crack.motion.touch_log import TouchLog, TouchRecord
from drake_crack.planning.contacts import Contact, ContactPlan
from drake_crack.scenario import CracksConfig
from drake_crack.skeleton import KEY_END
from drake_crack.station.gelsight import GELSIGHT, webcam_K
from drake_crack.tactile.cracks import (FAKE, REAL, TACTILE, crack_record, cracks_geojson,
                                        find_cracks, vision_widths_m)
from drake_crack.tactile.reconstructor import make_report
from drake_crack.tactile.rejection import RejectionParams
from drake_crack.tactile.segmenter import TactileResult, TactileResults

X_WE0 = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.07])
X_WC0 = X_WE0 @ GELSIGHT.X_GC
ALONG_W = X_WC0.rotation().multiply([1.0, 0.0, 0.0])
CHAIN_STEP_M = 0.00036          # the camera's pixel on the part


def _gap_mask(width_m: float) -> np.ndarray:
    """A straight gap along the tactile image's x axis through the view's centre."""
    K = webcam_K()
    v = np.arange(GELSIGHT.image_height_px)[:, None]
    y = (v - K[1, 2]) / K[1, 1] * GELSIGHT.Z_c_m
    return np.broadcast_to(np.abs(y) <= width_m / 2,
                           (GELSIGHT.image_height_px, GELSIGHT.image_width_px)).copy()


def _gap_mask_between(width_m: float, along_m: tuple[float, float], shift_m: float) -> np.ndarray:
    """``_gap_mask`` only where the view of a touch ``shift_m`` along the gap sees it between
    ``along_m`` (from the view's centre at no shift, m)."""
    K = webcam_K()
    u = np.arange(GELSIGHT.image_width_px)[None, :]
    along = shift_m + (u - K[0, 2]) / K[0, 0] * GELSIGHT.Z_c_m
    return _gap_mask(width_m) & (along >= along_m[0]) & (along <= along_m[1])


def _inspection(width_m: float, felt: bool, length_m: float = 0.03, chain_offset_m: float = 0.0,
                gap_along_m: tuple[float, float] | None = None, ends: bool = False):
    """A plan of one edge along the gap (``chain_offset_m`` to its side: the camera's calibration
    error; with ``ends`` its ends are the crack's, key points of the plan), three touches 11 mm
    apart on it, their masks (the gap's — through every view, or only between ``gap_along_m`` —
    or empty: a painted fake), and the report the reconstructor makes of them."""
    n = int(length_m / CHAIN_STEP_M)
    chain_W = np.array([X_WC0.multiply([x, chain_offset_m, GELSIGHT.Z_c_m])
                        for x in np.linspace(-length_m / 2, length_m / 2, n)])
    pixels = np.column_stack([np.full(n, 5), 10 + np.arange(n)])
    skeleton = np.zeros((12, n + 20), bool)
    skeleton[pixels[:, 0], pixels[:, 1]] = True
    shifts = [-0.011, 0.0, 0.011]
    contacts = [Contact(p_W=X_WC0.multiply([s, 0.0, GELSIGHT.Z_c_m]), R_W=np.eye(3), edge=0,
                        edges=(0,), pixel_rc=(5, 10 + int((s + length_m / 2) / CHAIN_STEP_M)),
                        kind="interior") for s in shifts]
    plan = ContactPlan(contacts=contacts, edges={0: chain_W}, edge_pixels={0: pixels},
                       skeleton=skeleton, key_points=[(tuple(pixels[0]), KEY_END),
                                                      (tuple(pixels[-1]), KEY_END)] if ends
                       else [])
    records = []
    for k, s in enumerate(shifts):
        X_WE = RigidTransform(s * ALONG_W) @ X_WE0
        records.append(TouchRecord(
            index=k, target_id=k, edge=0, label="interior", reason="force_threshold",
            force_N=6.0, t_start_s=0, t_contact_s=0, t_end_s=0, wall_s=0, q=np.zeros(6),
            X_WE=X_WE.GetAsMatrix4(), X_WF_target=X_WE.GetAsMatrix4(), wrench_W=np.zeros(6),
            image=np.zeros((2, 2, 3), np.uint8), press_force_N=0.0))
    masks = [(_gap_mask(width_m) if gap_along_m is None else
              _gap_mask_between(width_m, gap_along_m, s)) if felt else
             np.zeros_like(_gap_mask(width_m)) for s in shifts]
    results = TactileResults(tuple(TactileResult(k, m, float(m.mean()))
                                   for k, m in enumerate(masks)))
    log = TouchLog(tuple(records))
    report = make_report(plan, log, results, GELSIGHT.X_GC, None)
    return plan, log, report, chain_W


def _find(plan, log, report, config=CracksConfig()):
    visual = np.zeros(plan.skeleton.shape, bool)
    K = np.array([[920.0, 0, 320], [0, 920.0, 6], [0, 0, 1]])
    return find_cracks(plan, report, log, visual, K, X_WC0, config,
                       RejectionParams().min_area_fraction)


@pytest.mark.parametrize("width_m", [0.0005, 0.0012, 0.0025])
def test_the_width_profile_of_a_known_gap_is_within_0_03_mm(width_m):
    plan, log, report, _ = _inspection(width_m, felt=True)
    (crack,) = _find(plan, log, report)
    assert crack.verdict == REAL and crack.felt == [0, 1, 2] and crack.flat == []
    tactile = crack.widths_mm(TACTILE)
    # The three 14 mm views cover 36 mm of the 30 mm chain: every millimetre is felt.
    assert len(tactile) >= 29
    assert np.abs(tactile - 1e3 * width_m).max() <= 0.03
    assert crack.max_width_mm == pytest.approx(1e3 * width_m, abs=0.03)
    assert crack.length_mm == pytest.approx(30.0, abs=0.3)


def test_a_crack_goes_on_past_the_visual_chain_as_far_as_the_touches_felt_it():
    """The camera saw 20 mm of a 30 mm gap (a crack's thin ends are what a mask loses): the
    touches, whose views reach 7 mm past the chain, carry it on to the gap's ends; where the
    gap ends with the chain, it is not carried on."""
    plan, log, report, _ = _inspection(0.0008, felt=True, length_m=0.02,
                                       gap_along_m=(-0.015, 0.015), ends=True)
    (crack,) = _find(plan, log, report)
    # A mask's skeleton stops up to half a width (0.4 mm) short of a square end.
    assert crack.length_mm == pytest.approx(30.0 - 0.8, abs=0.5)
    p_C = X_WC0.inverse().multiply(np.array([w.p_W for w in crack.samples]).T).T
    assert p_C[:, 0].min() == pytest.approx(-0.015 + 0.0004, abs=5e-4)
    assert p_C[:, 0].max() == pytest.approx(0.015 - 0.0004, abs=5e-4)
    assert np.abs(crack.widths_mm(TACTILE) - 0.8).max() <= 0.03
    plan, log, report, _ = _inspection(0.0008, felt=True, length_m=0.02,
                                       gap_along_m=(-0.01, 0.01), ends=True)
    (crack,) = _find(plan, log, report)
    assert crack.length_mm == pytest.approx(20.0, abs=0.5)


def test_the_centreline_follows_the_touches_not_the_cameras_calibration_error():
    plan, log, report, _ = _inspection(0.0015, felt=True, chain_offset_m=0.0015)
    (crack,) = _find(plan, log, report)
    p_C = X_WC0.inverse().multiply(np.array([w.p_W for w in crack.samples]).T).T
    assert np.abs(p_C[:, 1]).max() <= 1e-4          # on the gap, 1.5 mm off the visual chain
    assert np.abs(crack.widths_mm(TACTILE) - 1.5).max() <= 0.03
    assert crack.length_mm == pytest.approx(30.0, abs=0.3)


def test_a_fake_is_reported_fake_with_its_empty_touches():
    plan, log, report, _ = _inspection(0.001, felt=False)
    (crack,) = _find(plan, log, report)
    assert crack.verdict == FAKE and crack.felt == [] and crack.flat == [0, 1, 2]
    record = crack_record(crack, RigidTransform(), CracksConfig())
    assert record["evidence"] == {"felt": [], "flat": [0, 1, 2]}
    assert "exceeds_tolerable" not in record and record["width_source"] == "vision"


def test_an_untouched_crack_is_unconfirmed():
    plan, log, report, _ = _inspection(0.001, felt=True)
    (crack,) = _find(plan, TouchLog(()), make_report(plan, TouchLog(()), TactileResults(()),
                                                     GELSIGHT.X_GC, None))
    assert crack.verdict == "unconfirmed" and crack.touches == []


def test_width_class_follows_the_exposure():
    plan, log, report, _ = _inspection(0.00025, felt=True)
    (crack,) = _find(plan, log, report)
    assert not crack_record(crack, RigidTransform(), CracksConfig())["exceeds_tolerable"]
    seawater = crack_record(crack, RigidTransform(), CracksConfig(exposure="seawater"))
    assert seawater["exceeds_tolerable"] and seawater["tolerable_width_mm"] == 0.15


def test_cracks_geojson_parses_and_is_in_the_structure_frame_in_mm():
    plan, log, report, _ = _inspection(0.001, felt=True)
    (crack,) = _find(plan, log, report)
    X_WS = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.45, 0.02, 0.07 - 0.02])
    record = crack_record(crack, X_WS, CracksConfig())
    collection = json.loads(json.dumps(cracks_geojson([record])))
    (feature,) = collection["features"]
    assert collection["type"] == "FeatureCollection"
    assert feature["geometry"]["type"] == "LineString"
    assert feature["properties"]["verdict"] == REAL
    coordinates = np.array(feature["geometry"]["coordinates"])
    expected_S = X_WS.inverse().multiply(crack.centrelines_W()[0].T).T
    np.testing.assert_allclose(coordinates, 1e3 * expected_S[:, :2], atol=1e-3)


def test_the_visual_width_is_the_masks_width_on_the_surface():
    K = np.array([[920.0, 0, 100.0], [0, 920.0, 50.0], [0, 0, 1]])
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.33])
    mask = np.zeros((100, 200), bool)
    mask[45:54, 20:180] = True                          # 9 px at 0.33 m: 3.23 mm
    pixels = np.column_stack([np.full(100, 49), 50 + np.arange(100)])
    points_W = np.column_stack([(pixels[:, 1] - 100) / 920 * 0.33, np.zeros(100), np.zeros(100)])
    widths = vision_widths_m(pixels, points_W, mask, K, X_WC)
    # Within the half pixel a band of odd pixel count reads wide (SKELETON_DISTANCE_BIAS_PX).
    assert widths == pytest.approx(9 * 0.33 / 920, abs=0.5 * 0.33 / 920 + 1e-9)


def test_scores_match_reported_cracks_to_the_true_ones():
    width = 0.0012
    plan, log, report, chain_W = _inspection(width, felt=True)
    (crack,) = _find(plan, log, report)
    X_WS = RigidTransform(X_WC0.multiply([0.0, 0.0, GELSIGHT.Z_c_m]))
    ends_S = X_WS.inverse().multiply(chain_W[[0, -1]].T).T[:, :2]
    gt = {"real_cracks": [{"centreline_m": ends_S.tolist(), "widths_m": [width, width]}],
          "fakes": [{"centreline_m": (ends_S + [0.0, 0.05]).tolist()}]}
    scores = crack_scores([crack], gt, X_WS)
    assert (scores["matched"], scores["missed"], scores["spurious"]) == (1, 0, 0)
    assert scores["width_error_mm"]["max"] <= 0.03
    assert scores["length_error_pct"]["mean"] <= 1.0
    elsewhere = {"real_cracks": [{"centreline_m": (ends_S + [0.0, 0.02]).tolist(),
                                  "widths_m": [width, width]}], "fakes": []}
    scores = crack_scores([crack], elsewhere, X_WS)
    assert (scores["matched"], scores["missed"], scores["spurious"]) == (0, 1, 1)


def test_meshcat_shows_the_plan_the_touches_and_at_the_end_the_verdicts():
    from pydrake.common.value import AbstractValue
    from pydrake.geometry import Meshcat, MeshcatParams

    from drake_crack.tactile.meshcat_view import ROOT, InspectionView

    plan, log, report, _ = _inspection(0.001, felt=True)
    plan.capture_time_s = 0.0
    results = TactileResults(tuple(TactileResult(k, _gap_mask(0.001), 0.05) for k in range(3)))
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    view = InspectionView(meshcat, X_WC0.translation(), 0.25)
    context = view.CreateDefaultContext()
    for name, value in [("contact_plan", plan), ("touch_log", TouchLog(log.records[:2])),
                        ("tactile_results", results), ("X_EC", GELSIGHT.X_GC)]:
        view.GetInputPort(name).FixValue(context, AbstractValue.Make(value))
    view.ForcedPublish(context)
    assert all(meshcat.HasPath(f"{ROOT}/contacts/{k}") for k in range(3))
    assert meshcat.HasPath(f"{ROOT}/edges/0/seen") and meshcat.HasPath(f"{ROOT}/felt/1")
    assert not meshcat.HasPath(f"{ROOT}/felt/2") and not meshcat.HasPath(f"{ROOT}/edges/0/verdict")
    view.GetInputPort("touch_log").FixValue(context, AbstractValue.Make(log))
    view.ForcedPublish(context)
    assert meshcat.HasPath(f"{ROOT}/felt/2") and not meshcat.HasPath(f"{ROOT}/edges/0/verdict")
    view.draw_verdicts(plan, report, 1.0)
    assert meshcat.HasPath(f"{ROOT}/edges/0/verdict")


def test_a_branched_crack_over_two_true_cracks_matches_both():
    plan, log, report, chain_W = _inspection(0.001, felt=True)
    (crack,) = _find(plan, log, report)
    X_WS = RigidTransform(X_WC0.multiply([0.0, 0.0, GELSIGHT.Z_c_m]))
    ends_S = X_WS.inverse().multiply(chain_W[[0, -1]].T).T[:, :2]
    middle = ends_S.mean(axis=0)
    gt = {"real_cracks": [{"centreline_m": [ends_S[0].tolist(), middle.tolist()],
                           "widths_m": [0.001, 0.001]},
                          {"centreline_m": [middle.tolist(), ends_S[1].tolist()],
                           "widths_m": [0.001, 0.001]}], "fakes": []}
    scores = crack_scores([crack], gt, X_WS)
    assert (scores["matched"], scores["missed"], scores["spurious"]) == (2, 0, 0)
    assert scores["length_error_pct"]["max"] <= 3.0


def test_the_report_crops_camera_pictures_inlines_jpeg_and_keeps_full_pngs(tmp_path):
    import cv2

    from drake_crack.evaluation.report import crop_camera_pictures, part_box, write_report

    part = np.zeros((720, 1280), bool)
    part[200:500, 300:900] = True
    camera = np.random.default_rng(0).integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    other = np.zeros((100, 150, 3), np.uint8)
    pictures = crop_camera_pictures({"camera": camera, "top": other}, part.shape, part_box(part))
    assert pictures["camera"].shape == (300 + 80, 600 + 80, 3)
    assert pictures["top"].shape == other.shape
    plan, log, report, _ = _inspection(0.001, felt=True)
    (crack,) = _find(plan, log, report)
    page = write_report(tmp_path / "report.html", {"structure": "x", "seed": 0,
                                                    "noise": {"camera": {"color_sigma": 2.0}}},
                        pictures, [crack_record(crack, RigidTransform(), CracksConfig())])
    text = page.read_text()
    assert "data:image/jpeg;base64," in text and "data:image/png" not in text
    assert "noise.camera.color_sigma" in text and "exceeds 0.3 mm (humidity)" in text
    full = sorted((tmp_path / "report_files").glob("*.png"))
    assert len(full) == 2 and cv2.imread(str(full[0])).shape == pictures["camera"].shape


def test_background_segmentation_lands_every_frame_in_the_state():
    """An arm streaming from the loop: frames are segmented off it, and every captured frame's
    result reaches the state, the same as in the foreground."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    from drake_crack.tactile.segmenter import TactileCrackSegmenter, TactileSegmentation

    _, log, _, _ = _inspection(0.001, felt=True)
    image = np.full((GELSIGHT.image_height_px, GELSIGHT.image_width_px, 3), 128, np.uint8)
    records = tuple(r.__class__(**{**r.__dict__, "image": image}) for r in log.records)
    segmentation = TactileSegmentation()
    results = {}
    for background in (False, True):
        system = TactileCrackSegmenter(segmentation, 0.01, image.shape, background=background)
        context = system.CreateDefaultContext()
        system.GetInputPort("touch_log").FixValue(context, AbstractValue.Make(TouchLog(records)))
        system.GetInputPort("gelsight_reference").FixValue(context, AbstractValue.Make(image))
        simulator = Simulator(system, context)
        simulator.Initialize()
        port = system.GetOutputPort("tactile_results")
        for step in range(1, 400):
            simulator.AdvanceTo(0.01 * step)
            if len(port.Eval(context).results) == 3 and not system.busy():
                break
            time.sleep(0.01)
        results[background] = port.Eval(context).results
    assert [r.index for r in results[True]] == [0, 1, 2]
    for a, b in zip(results[False], results[True]):
        assert np.array_equal(a.mask, b.mask)


def test_junction_points_are_those_near_a_branch_point():
    """A T of a 100 px bar and a 30 px branch: the skeleton within twice the junction's
    inscribed radius of its branch point is marked; the rest measures its own branch."""
    import cv2
    from skimage.morphology import skeletonize

    from drake_crack.tactile.reconstruction import JUNCTION_REACH, junction_points

    mask = np.zeros((480, 640), bool)
    mask[190:290, :] = True                              # the bar, 100 px
    mask[290:, 305:335] = True                           # the branch, 30 px, down from it
    distance = cv2.distanceTransform(np.pad(mask, 1, constant_values=1).astype(np.uint8),
                                     cv2.DIST_L2, 5)[1:-1, 1:-1]
    skeleton = skeletonize(mask)
    marked = junction_points(skeleton, distance)
    rows, cols = np.nonzero(skeleton & ~marked)
    branch = cols > 300
    branch &= (cols < 340) & (rows > 300)
    # The branch's own points measure 30 px (twice the distance: 29-31); none near the bar does.
    assert branch.any()
    assert np.all(np.abs(2 * distance[rows[branch], cols[branch]] - 30) <= 2)
    marked_rows, marked_cols = np.nonzero(marked)
    centre = np.array([240, 320])
    reach = JUNCTION_REACH * distance[240, 320]
    assert marked.any()
    assert np.hypot(marked_rows - centre[0], marked_cols - centre[1]).max() <= reach + 2
    # Along the bar far from the junction the width is the bar's.
    far = (np.abs(rows - 240) < 3) & (np.abs(cols - 320) > reach + 5) & (cols > 60) & (cols < 580)
    assert far.any() and np.all(np.abs(2 * distance[rows[far], cols[far]] - 100) <= 2)


def test_a_crossing_branchs_points_do_not_widen_the_edge():
    """Tactile centreline points of a 1.0 mm crack along the chain and of a 2.5 mm crack crossing
    it at 15 mm: with the points' directions only the chain's own count (every step 1.0 mm);
    without them the crossing's widths enter the steps it crosses."""
    from drake_crack.tactile.cracks import edge_profile

    chain = np.column_stack([np.linspace(0.0, 0.03, 84), np.zeros(84), np.zeros(84)])
    along = np.column_stack([np.linspace(0.0, 0.03, 1500), np.zeros(1500), np.zeros(1500)])
    across = np.column_stack([np.full(200, 0.015), np.linspace(-0.002, 0.002, 200),
                              np.zeros(200)])
    points = np.vstack([along, across])
    widths = np.concatenate([np.full(len(along), 0.001), np.full(len(across), 0.0025)])
    tangents = np.vstack([np.tile([1.0, 0, 0], (len(along), 1)),
                          np.tile([0, 1.0, 0], (len(across), 1))])
    config = CracksConfig()
    with_directions = edge_profile(chain, np.full(84, 0.001), points, widths, config, tangents)
    measured = np.array([w.width_mm for w in with_directions if w.source == TACTILE])
    assert len(measured) >= 30 and np.abs(measured - 1.0).max() <= 1e-9
    without = edge_profile(chain, np.full(84, 0.001), points, widths, config)
    assert max(w.width_mm for w in without) > 1.5


def test_a_branchs_widths_are_scored_against_its_own_true_crack_at_a_junction():
    """A T of a 3 mm crack and a 0.5 mm branch: the branch's samples within reach of the wide
    crack near the junction are scored against the branch (error 0), not the wide crack."""
    from drake_crack.tactile.cracks import Crack, WidthSample

    gt = {"real_cracks": [
        {"centreline_m": [[-0.02, 0.0], [0.02, 0.0]], "widths_m": [0.003, 0.003]},
        {"centreline_m": [[0.0, 0.0], [0.0, 0.03]], "widths_m": [0.0005, 0.0005]}],
        "fakes": []}
    wide = [WidthSample(1e3 * x, np.array([x, 0.0, 0.0]), 3.0, TACTILE)
            for x in np.arange(-0.02, 0.0201, 0.001)]
    branch = [WidthSample(1e3 * y, np.array([0.0, y, 0.0]), 0.5, TACTILE)
              for y in np.arange(0.0005, 0.0301, 0.001)]
    crack = Crack(id=0, verdict=REAL, edges=[0, 1], profiles={0: wide, 1: branch})
    scores = crack_scores([crack], gt, RigidTransform())
    assert (scores["matched"], scores["spurious"]) == (2, 0)
    assert scores["width_error_mm"]["max"] <= 1e-9


def _line_points(start_m, end_m, width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Tactile centreline points a gel pixel apart from ``start_m`` to ``end_m`` (x, y in m, on
    the z = 0 plane) and their widths."""
    start, end = np.r_[start_m, 0.0], np.r_[end_m, 0.0]
    n = int(np.linalg.norm(end - start) / GELSIGHT.pixel_m) + 1
    return np.linspace(start, end, n), np.full(n, width_m)


def _piece(start_m, end_m, width_mm: float) -> list:
    from drake_crack.tactile.cracks import WidthSample

    p, _ = _line_points(start_m, end_m, 0.0)
    s = 1e3 * np.linalg.norm(p - p[0], axis=1)
    return [WidthSample(float(a), q, width_mm, TACTILE) for a, q in zip(s[::40], p[::40])]


def test_a_fork_the_camera_saw_as_one_crack_gets_its_other_arm_from_the_touches():
    """A 1.0 mm crack along x, and a 0.8 mm arm leaving it at x = 10 mm, 2.5 mm aside at
    x = 25 mm (9.5°): the touches felt both, the centreline follows the first only. The arm is
    found with its widths, from the fork (its points leave the centreline's band 3 mm further
    on) to its end."""
    from drake_crack.tactile.cracks import tactile_branches

    main, main_w = _line_points([0.0, 0.0], [0.03, 0.0], 0.001)
    arm, arm_w = _line_points([0.01, 0.0], [0.025, 0.0025], 0.0008)
    points, widths = np.vstack([main, arm]), np.concatenate([main_w, arm_w])
    # Two touches over it, a robot repeatability (30 µm) apart.
    twice = np.vstack([points, points + [3e-5, 0.0, 0.0]])
    touch = np.repeat([0, 1], len(points))
    pieces = [_piece([0.0, 0.0], [0.03, 0.0], 1.0)]
    (branch,) = tactile_branches(twice, np.tile(widths, 2), touch, pieces, CracksConfig())
    p = np.array([w.p_W for w in branch])
    assert np.linalg.norm(p[0, :2] - [0.01, 0.0]) <= 3e-4
    assert np.linalg.norm(p[-1, :2] - [0.025, 0.0025]) <= 1e-4
    arm_mm = 1e3 * np.hypot(0.015, 0.0025)
    assert branch[-1].s_mm == pytest.approx(arm_mm, abs=0.3)
    assert all(w.source == TACTILE and w.width_mm == pytest.approx(0.8) for w in branch)
    # One touch's alone (the tactile network's false crack is one view's) is no branch.
    assert tactile_branches(points, widths, np.zeros(len(points), int), pieces,
                            CracksConfig()) == []
    assert len(tactile_branches(points, widths, np.zeros(len(points), int), pieces,
                                CracksConfig(branch_touches=1))) == 1


def test_no_branch_from_a_wide_cracks_skeleton_a_short_spur_or_the_crack_beside():
    """Skeleton points 1.2 mm off the centreline inside a 3 mm crack, a 1.5 mm spur (shorter
    than ``min_branch_mm``) and the points of a neighbouring crack that has its own centreline
    are no branch; with ``min_branch_mm`` below the spur's length, the spur is one."""
    from drake_crack.tactile.cracks import tactile_branches

    wide, wide_w = _line_points([0.0, 0.0012], [0.02, 0.0012], 0.003)
    spur, spur_w = _line_points([0.0, -0.04], [0.0015, -0.04 - 0.0015], 0.0005)
    beside, beside_w = _line_points([0.0, 0.01], [0.02, 0.01], 0.001)
    points = np.vstack([wide, spur, beside])
    widths = np.concatenate([wide_w, spur_w, beside_w])
    pieces = [_piece([0.0, 0.0], [0.02, 0.0], 3.0), _piece([-0.01, -0.04], [0.01, -0.04], 0.5),
              _piece([0.0, 0.01], [0.02, 0.01], 1.0)]
    touch = np.zeros(len(points), int)
    config = CracksConfig(branch_touches=1)
    assert tactile_branches(points, widths, touch, pieces, config) == []
    (found,) = tactile_branches(points, widths, touch, pieces,
                                CracksConfig(branch_touches=1, min_branch_mm=1.0))
    assert found[-1].s_mm == pytest.approx(1e3 * np.hypot(0.0015, 0.0015), abs=0.3)


def test_an_arm_two_views_see_apart_over_different_stretches_is_a_branch():
    """A 6 mm arm 2 mm beside its crack's centreline, under two views: one sees it apart over
    its first 4 mm, the next (the view over the fork, where the masks merge the arms) over its
    last 3 mm. Each felt over 2 mm of it (``min_branch_mm``), so it is a branch, though neither
    felt three quarters of it. One view over 5 mm and the other over 1.5 mm is no branch, nor
    one view over all of it and the other over 0.5 mm at each end (a gap is not felt)."""
    from drake_crack.tactile.cracks import tactile_branches

    arm, arm_w = _line_points([0.01, 0.002], [0.016, 0.002], 0.001)
    x = arm[:, 0]
    pieces = [_piece([0.0, 0.0], [0.03, 0.0], 1.0)]

    def seen(first_mm: float, last_mm: float, also_first_mm: float = 0.0):
        a = (x <= 0.01 + first_mm / 1e3)
        b = (x >= 0.016 - last_mm / 1e3) | (x <= 0.01 + also_first_mm / 1e3)
        points = np.vstack([arm[a], arm[b] + [3e-5, 0.0, 0.0]])
        return (points, np.concatenate([arm_w[a], arm_w[b]]),
                np.r_[np.zeros(a.sum(), int), np.ones(b.sum(), int)])

    (branch,) = tactile_branches(*seen(4.0, 3.0), pieces, CracksConfig())
    assert branch[-1].s_mm >= 5.5
    assert all(w.width_mm == pytest.approx(1.0) for w in branch)
    assert tactile_branches(*seen(5.0, 1.5), pieces, CracksConfig()) == []
    assert tactile_branches(*seen(6.0, 0.5, 0.5), pieces, CracksConfig()) == []
    assert len(tactile_branches(*seen(6.0, 2.5), pieces, CracksConfig())) == 1


def test_a_stretch_two_pieces_follow_is_reported_once():
    """A 30 mm crack along x and, reported as a second crack, an edge that runs 6 mm along it
    (0.2 mm aside: a junction's short edge) before turning away up y for 10 mm: the second is cut
    back to where it leaves the first, keeping the sample where it meets it. An edge lying on
    the first from end to end is dropped when its crack has another piece; a crack crossing the
    first keeps its samples on both sides, and its crossing."""
    from drake_crack.tactile.cracks import Crack, WidthSample, drop_repeated_stretches

    def samples(points):
        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
        return [WidthSample(1e3 * a, p, 1.0, TACTILE) for a, p in zip(s, points)]

    def line(a, b, n):
        return np.linspace(np.r_[a, 0.0], np.r_[b, 0.0], n)

    main = Crack(0, REAL, [0], profiles={0: samples(line([0.0, 0.0], [0.03, 0.0], 31))})
    along = np.vstack([line([0.010, 0.0002], [0.016, 0.0002], 7),
                       line([0.016, 0.001], [0.016, 0.010], 10)])
    turning = Crack(1, REAL, [1, 2], profiles={1: samples(along),
                                               2: samples(line([0.012, 0.0001],
                                                               [0.018, 0.0001], 7))})
    crossing = Crack(2, REAL, [3], profiles={3: samples(line([0.025, -0.005],
                                                             [0.025, 0.005], 11))})
    drop_repeated_stretches([main, turning, crossing], 0.0005, 0.002)
    assert len(main.profiles[0]) == 31
    p = np.array([w.p_W for w in turning.profiles[1]])
    np.testing.assert_allclose(p[0, :2], [0.016, 0.0002])
    assert len(p) == 11 and 2 not in turning.profiles
    assert len(crossing.profiles[3]) == 11
    assert turning.length_mm == pytest.approx(0.8 + 9.0, abs=1e-6)


@pytest.mark.parametrize("angle_deg", [90.0, 30.0, 15.0])
def test_a_junctions_edges_keep_their_length(angle_deg):
    """One crack of three edges meeting at a junction (a 20 mm edge, its 15 mm continuation and
    a 10 mm branch leaving at ``angle_deg``): each edge leaves the others within a millimetre or
    two, so none is cut and the crack is 45 mm long."""
    from drake_crack.tactile.cracks import Crack, WidthSample, drop_repeated_stretches

    def samples(a, b):
        a, b = np.r_[a, 0.0], np.r_[b, 0.0]
        length_mm = 1e3 * np.linalg.norm(b - a)
        s = np.r_[0.0, np.arange(0.5, length_mm, 1.0), length_mm]
        return [WidthSample(float(v), a + (b - a) * v / length_mm, 1.0, TACTILE) for v in s]

    t = np.radians(angle_deg)
    crack = Crack(0, REAL, [0, 1, 2], profiles={
        0: samples([-0.02, 0.0], [0.0, 0.0]), 1: samples([0.0, 0.0], [0.015, 0.0]),
        2: samples([0.0, 0.0], [0.01 * np.cos(t), 0.01 * np.sin(t)])})
    drop_repeated_stretches([crack], 0.0005, 0.002)
    assert crack.length_mm == pytest.approx(45.0, abs=1e-6)
