"""Gaps wider than the tactile network sees, found as flat gel the gel falls into from walls on
opposite sides (issue 25)."""

import numpy as np
import pytest

from drake_crack.scenario import ScenarioError, WideGapConfig, load_scenario
from drake_crack.station.gelsight import GELSIGHT, webcam_K
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.station.gelsight_variation import (SensorVariationConfig, difference_image,
                                                    draw_frame, draw_unit, reference_frame,
                                                    render_varied)
from drake_crack.tactile.rims import rims_of_lines, same_line
from drake_crack.tactile.wide_gap import find_wide_gaps, with_wide_gaps

PRESS_M = 0.0003                      # a 5–8 N press indents the gel about this much
RENDERER = TactileRenderer()


def _x_m() -> np.ndarray:
    """Each column's gel-plane x (m) from the optical centre."""
    K = webcam_K()
    return (np.arange(GELSIGHT.image_width_px) - K[0, 2]) / K[0, 0] * GELSIGHT.Z_c_m


def _y_m() -> np.ndarray:
    """Each row's gel-plane y (m) from the optical centre."""
    K = webcam_K()
    return (np.arange(GELSIGHT.image_height_px) - K[1, 2]) / K[1, 1] * GELSIGHT.Z_c_m


def _across_m(angle_rad: float) -> np.ndarray:
    """Each pixel's gel-plane distance (m) from the line through the optical centre at
    ``angle_rad`` to the image's columns."""
    return -np.sin(angle_rad) * _x_m()[None, :] + np.cos(angle_rad) * _y_m()[:, None]


def _frame(untouched: np.ndarray, seed: int = 0) -> np.ndarray:
    """The tactile frame of a flat press with the gel untouched where ``untouched`` is set."""
    height = np.where(untouched, 0.0, PRESS_M).astype(np.float32)
    return RENDERER.render(height, np.random.default_rng(seed))


def _strip(offset_m: float, width_m: float, angle_rad: float) -> np.ndarray:
    return np.abs(_across_m(angle_rad) - offset_m) <= width_m / 2


@pytest.mark.parametrize("width_mm, angle_deg, offset_mm",
                         [(4.0, 0.0, 0.0), (6.0, 8.0, -0.5), (8.0, 90.0, 1.0), (6.0, 135.0, 0.0)])
def test_a_wide_gap_found_lies_between_its_walls(width_mm, angle_deg, offset_mm):
    """The gap found is the gap: IoU with the untouched gel over 0.95, and each wall (the
    mask's edge along any line across it) within 0.2 mm of the gap's."""
    gap = _strip(offset_mm * 1e-3, width_mm * 1e-3, np.radians(angle_deg))
    found = find_wide_gaps(_frame(gap, seed=int(width_mm)), WideGapConfig()).gaps
    assert _iou(found, gap) > 0.95
    across_m = _across_m(np.radians(angle_deg)) - offset_mm * 1e-3
    # Where the gap is found across it, gel-plane metres from the gap's centreline.
    # (The picture is magnified by the press, Z_c / (Z_c − δ) = 1.5 %: up to 0.06 mm at a wall.)
    assert abs(across_m[found].min() + width_mm * 1e-3 / 2) < 0.0002
    assert abs(across_m[found].max() - width_mm * 1e-3 / 2) < 0.0002


@pytest.mark.parametrize("press_mm", [0.3, 0.6, 1.0])
def test_a_deeper_press_leaves_the_walls_where_they_are(press_mm):
    """Each wall of a 6 mm gap is found within 1.5 px (0.03 mm) of where the webcam sees it, at
    a light and at deep presses: the deeper the press, the farther the rim spreads both ways
    from the wall (a band of fixed width read them 2–7 px inside the gap)."""
    gap = _strip(0.0, 0.006, 0.0)
    height = np.where(gap, 0.0, press_mm * 1e-3).astype(np.float32)
    found = find_wide_gaps(RENDERER.render(height, np.random.default_rng(1)),
                           WideGapConfig()).gaps
    rows = np.nonzero(found[:, GELSIGHT.image_width_px // 2])[0]
    centre_px = webcam_K()[1, 2]
    wall_px = 0.003 / GELSIGHT.pixel_m * RENDERER.magnification(height)
    assert abs(centre_px - rows.min() - wall_px) < 1.5
    assert abs(rows.max() - centre_px - wall_px) < 1.5


def _iou(found: np.ndarray, truth: np.ndarray) -> float:
    return float((found & truth).sum() / (found | truth).sum())


def _part_edges() -> list[np.ndarray]:
    """Untouched gel that is not a gap: the pad over the part's edge, over its corner, and over
    an 8 mm gap whose far wall lies off the view (one wall in view: the same picture)."""
    across_m = _across_m(0.0)
    return [across_m > 0.002, (across_m > 0.0015) | (_x_m()[None, :] > 0.002),
            (across_m > -0.001) & (across_m < 0.009)]


def test_a_gap_the_network_sees_a_part_edge_and_a_flat_press_give_no_gap():
    """Each is seen as what it is — two walls 2 mm apart (under ``min_width_mm``), flat gel the
    gel falls into from one side only (a part's edge or corner, a gap with one wall in view), no
    wall — and none is taken for a wide gap."""
    narrow = _strip(0.0, 0.002, 0.2)
    for untouched in (narrow, *_part_edges(), np.zeros_like(narrow)):
        assert not find_wide_gaps(_frame(untouched), WideGapConfig()).gaps.any()


def test_flat_gel_beside_one_wall_is_kept_apart_grown_to_its_wall():
    """A part's edge, its corner and a gap with one wall in view are each found as flat gel the
    gel falls into from one side (``WideGaps.one_wall``), not as a gap: the picture alone
    cannot tell them apart (the part's outline does, ``tactile.reconstruction.one_wall_gaps``).
    Each covers its untouched gel, its wall within the gaps' 0.2 mm; a flat press, the ridge
    beside two cracks and a 2 mm crack give none."""
    for untouched in _part_edges():
        found = find_wide_gaps(_frame(untouched), WideGapConfig())
        assert not found.gaps.any()
        assert _iou(found.one_wall, untouched) > 0.95
        wall_px = np.abs(found.one_wall.astype(int) - untouched.astype(int)).sum(axis=0)
        assert np.median(wall_px) * GELSIGHT.pixel_m < 0.0002
    narrow = _strip(0.0, 0.002, 0.2)
    two_cracks = _strip(-0.003, 0.0015, 0.1) | _strip(0.003, 0.0015, 0.1)
    for untouched in (np.zeros_like(narrow), two_cracks, narrow):
        assert not find_wide_gaps(_frame(untouched), WideGapConfig()).one_wall.any()


def test_the_ridge_between_two_cracks_and_a_raised_strip_are_not_a_gap():
    """Flat gel the gel rises into is pressed part, not a gap: the ridge between two 1.5 mm
    cracks 6 mm apart, and a pressed 5 mm ridge with the gel untouched on both sides (each side
    falls from one wall only)."""
    two_cracks = _strip(-0.003, 0.0015, 0.1) | _strip(0.003, 0.0015, 0.1)
    ridge = ~_strip(0.0, 0.005, 0.1)
    for untouched in (two_cracks, ridge):
        assert not find_wide_gaps(_frame(untouched), WideGapConfig()).gaps.any()


def _tilted_press(top_m: float, bottom_m: float, crack: np.ndarray) -> np.ndarray:
    """The height map (m) of a press tilted about the columns — ``top_m`` deep at the top row,
    ``bottom_m`` at the bottom, untouched where it does not reach — over ``crack``."""
    y_m = _y_m()[:, None] + 0.0 * _x_m()[None, :]
    share = (y_m - y_m.min()) / (y_m.max() - y_m.min())
    height_m = np.clip(top_m + (bottom_m - top_m) * share, 0.0, None)
    return np.where(crack, 0.0, height_m).astype(np.float32)


def test_a_tilted_shallow_press_over_a_narrow_crack_gives_no_gap():
    """A press tilted 2.7° (0.5 mm deep at one side of the view, none at the other) over a 3 mm
    crack: the gel falls into the crack on the deep side and off the part where the pad lifts,
    and the flat part between is neither a gap nor one wall (``MIN_FALLING_SHARE``; it was taken
    for a gap of a third of the frame). The same press over a 3.5 mm gap deeper in the view
    still finds it."""
    narrow = _strip(0.0, 0.003, np.radians(-30.0))
    found = find_wide_gaps(RENDERER.render(_tilted_press(0.0005, 0.0, narrow),
                                           np.random.default_rng(0)), WideGapConfig())
    assert not found.gaps.any() and not found.one_wall.any()
    wide = _strip(0.0035, 0.0035, np.radians(80.0))
    found = find_wide_gaps(RENDERER.render(_tilted_press(0.00088, 0.0001, wide),
                                           np.random.default_rng(0)), WideGapConfig()).gaps
    assert _iou(found, wide) > 0.9


def _bent(bow_m: float) -> np.ndarray:
    """A 5 mm gap whose centreline bows by ``bow_m`` within the view."""
    centre_m = bow_m * np.cos(np.pi * _x_m() / GELSIGHT.view_width_m)
    return np.abs(_across_m(0.0) - centre_m[None, :]) <= 0.0025


def _kinked(angle_deg: float) -> np.ndarray:
    """A 5 mm gap turning by ``angle_deg`` at the view's centre."""
    x_m = _x_m()[None, :]
    return (((np.abs(_across_m(0.0)) <= 0.0025) & (x_m <= 0))
            | ((np.abs(_across_m(np.radians(angle_deg))) <= 0.0025) & (x_m >= 0)))


def test_a_gap_that_bends_or_turns_within_the_view_is_found_whole():
    """Its walls are not straight lines — bowing 0.5 and 2 mm across the view, turning 40° in
    its middle — and the gap found follows them (IoU over 0.95)."""
    for gap in (_bent(0.0005), _bent(0.002), _kinked(40.0)):
        assert _iou(find_wide_gaps(_frame(gap), WideGapConfig()).gaps, gap) > 0.95


def test_the_gap_is_reproducible_and_can_be_switched_off():
    frame = _frame(_strip(0.0, 0.006, 0.0))
    assert find_wide_gaps(frame, WideGapConfig()).gaps.any()
    np.testing.assert_array_equal(find_wide_gaps(frame, WideGapConfig()).gaps,
                                  find_wide_gaps(frame.copy(), WideGapConfig()).gaps)
    assert not find_wide_gaps(frame, WideGapConfig(enabled=False)).gaps.any()


def test_the_photometric_model_gives_the_colour_of_a_gentle_slope():
    """``colour_per_gradient`` (read off planes tilted by 5 %) predicts the shading of planes
    tilted by 2 % along columns, rows and both, to 10 %: the small-slope model is linear."""
    h, w = RENDERER._small
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float32) * np.float32(RENDERER._pixel_m)
    flat = RENDERER.shade(np.zeros((h, w), np.float32))[h // 2, w // 2]
    model = RENDERER.colour_per_gradient()
    for slope in ((0.02, 0.0), (0.0, -0.02), (0.014, 0.014)):
        tilted = RENDERER.shade(np.float32(slope[0]) * cols + np.float32(slope[1]) * rows)
        change = (tilted[h // 2, w // 2] - flat) * 255.0
        np.testing.assert_allclose(change, model @ np.array(slope), rtol=0.1,
                                   atol=0.1 * np.abs(change).max())


def test_wide_gap_settings_are_validated():
    with pytest.raises(ScenarioError, match="wide_gaps.min_width_mm"):
        load_scenario(data="wide_gaps: {min_width_mm: -1.0}")
    with pytest.raises(ScenarioError, match="wide_gaps.enabled"):
        load_scenario(data="wide_gaps: {enabled: 3}")
    assert load_scenario(data="wide_gaps: {min_width_mm: 4.0}").wide_gaps.min_width_mm == 4.0


def test_a_gap_ends_where_it_ends_in_the_view():
    """5 mm gaps ending in the view — in a round cap 4.5 and 1.5 mm right of its centre, square
    5 mm right and 1 mm left of it: found (IoU over 0.95), and the gap found stops within 0.2 mm
    of the gap's end instead of running on to the view's border."""
    x_m = _x_m()[None, :]
    across_m = _across_m(0.0)
    within = np.abs(across_m) <= 0.0025
    for tip_m, round_cap in ((0.0045, True), (0.0015, True), (0.005, False), (-0.001, False)):
        if round_cap:
            gap = within & ((x_m <= tip_m - 0.0025)
                            | (np.hypot(x_m - (tip_m - 0.0025), across_m) <= 0.0025))
        else:
            gap = within & (x_m <= tip_m)
        found = find_wide_gaps(_frame(gap), WideGapConfig()).gaps
        assert _iou(found, gap) > 0.95
        columns = np.nonzero(found.any(axis=0))[0]
        assert abs(x_m[0, columns.max()] - tip_m) < 0.0002


def test_a_real_sensors_variations_are_read_against_its_reference_frame():
    """Sensors with printed marker dots and wear, LEDs moved, exposure, white balance and JPEG
    (``station.gelsight_variation``, every variation on): against each unit's no-contact
    reference frame, a straight 6 mm gap and one bowing 1 mm are found (IoU over 0.9 on the
    median unit, over 0.75 on every one of 6), and a part's edge and a ridge give no gap, read
    against the reference or not (without it the gaps themselves are mostly missed: the
    module's docstring)."""
    config = SensorVariationConfig(marker_share=1.0, wear_share=1.0)
    scores = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        unit, frame = draw_unit(config, rng), draw_frame(config, rng)
        renderer = TactileRenderer(unit.render)
        reference = reference_frame(renderer, unit, frame, np.random.default_rng(100 + seed))

        def found(untouched: np.ndarray, against_reference: bool = True) -> np.ndarray:
            height_m = np.where(untouched, 0.0, PRESS_M).astype(np.float32)
            image = render_varied(renderer, unit, frame, height_m, np.random.default_rng(seed))
            if against_reference:
                image = difference_image(image, reference)
            return find_wide_gaps(image, WideGapConfig()).gaps

        for gap in (_strip(0.0, 0.006, 0.3), _bent(0.001)):
            scores.append(_iou(found(gap), gap))
        for untouched in (_part_edges()[0], ~_strip(0.0, 0.005, 0.1)):
            assert not found(untouched).any()
            assert not found(untouched, against_reference=False).any()
    assert np.median(scores) > 0.9 and min(scores) > 0.75


def test_a_gap_replaces_the_networks_marks_along_it_or_fills_the_holes_it_left():
    """A gap the network missed replaces its marks along the gap's walls (the rims read as crack
    edges); one it marked, a little wide and with a hole where it left flat gel open, fills the
    hole and keeps the network's edges; its marks elsewhere stay; no gap, no change."""
    gap = np.zeros((100, 200), bool)
    gap[40:60, :] = True
    rims = np.zeros_like(gap)
    rims[36:40, :] = rims[60:64, :] = True
    far = np.zeros_like(gap)
    far[:5, 150:] = True                            # a crack 35 px (0.8 mm) from the gap
    np.testing.assert_array_equal(with_wide_gaps(rims | far, gap), gap | far)
    sees = np.zeros_like(gap)
    sees[37:63, :] = True                           # the network's own, 3 px wider each side
    holed = sees.copy()
    holed[45:55, 80:120] = False                    # and a hole in it
    np.testing.assert_array_equal(with_wide_gaps(holed | far, gap), sees | far)
    np.testing.assert_array_equal(with_wide_gaps(rims, np.zeros_like(gap)), rims)


def test_eval_tactile_scores_the_network_alone_on_request(monkeypatch, tmp_path):
    """``eval tactile --no-wide-gaps`` hands the evaluation the scenario's settings switched
    off; without the flag they are the scenario's."""
    import drake_crack.tactile.evaluate as evaluate
    from drake_crack.cli import main

    seen = []

    def fake_evaluate(weights, data_dir, out_dir, wide_gaps):
        seen.append(wide_gaps)
        return {"test_images": 0, "iou": 0.0, "tp_rate": 0.0, "pix_acc": 0.0}

    monkeypatch.setattr(evaluate, "evaluate_tactile", fake_evaluate)
    for flag in ([], ["--no-wide-gaps"]):
        assert main(["eval", "tactile", "--data", str(tmp_path), "--out", str(tmp_path),
                     *flag]) == 0
    assert [w.enabled for w in seen] == [True, False]
    assert seen[1].min_width_mm == load_scenario().wide_gaps.min_width_mm


def _rims_line_by_line(rho: np.ndarray, theta: np.ndarray) -> list[tuple[float, float]]:
    """The rule ``rims_of_lines`` states, applied one line at a time."""
    rims: list[list[tuple[float, float]]] = []
    for r, t in zip(rho, theta):
        for lines in rims:
            written = same_line(r, t, *lines[0])
            if written is not None:
                lines.append(written)
                break
        else:
            rims.append([(r, t)])
    return [tuple(np.mean(lines, axis=0)) for lines in rims]


def test_hough_lines_gather_into_rims_as_line_by_line():
    """Lines near each other, some written the other way round ((−ρ, θ ± π)), others near two
    rims at once: the rims are the line-by-line rule's, to float rounding."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 60))
        rho = rng.choice([-1.0, 1.0], n) * rng.uniform(0.0, 120.0, n)
        # Hough's θ lies in [0, π): a line near θ = 0 is also written near θ = π, −ρ.
        theta = (rng.choice([0.0, np.pi / 2, 1.0], n) + rng.normal(0.0, 0.06, n)) % np.pi
        found, expected = rims_of_lines(rho, theta), _rims_line_by_line(rho, theta)
        assert len(found) == len(expected)
        np.testing.assert_allclose(found, expected, atol=1e-9)
