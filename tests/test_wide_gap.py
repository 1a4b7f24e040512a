"""Gaps wider than the tactile network sees, found as the strip between two rims (issue 25)."""

import numpy as np
import pytest

from drake_crack.scenario import ScenarioError, WideGapConfig, load_scenario
from drake_crack.station.gelsight import GELSIGHT, webcam_K
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.tactile.rims import rims_of_lines, same_line
from drake_crack.tactile.wide_gap import find_walls, wide_gap_mask, with_wide_gaps

PRESS_M = 0.0003                      # a 5–8 N press indents the gel about this much
RENDERER = TactileRenderer()


def _across_m(angle_rad: float) -> np.ndarray:
    """Each pixel's gel-plane distance (m) from the line through the optical centre at
    ``angle_rad`` to the image's columns."""
    K = webcam_K()
    v, u = np.mgrid[0:GELSIGHT.image_height_px, 0:GELSIGHT.image_width_px]
    x = (u - K[0, 2]) / K[0, 0] * GELSIGHT.Z_c_m
    y = (v - K[1, 2]) / K[1, 1] * GELSIGHT.Z_c_m
    return -np.sin(angle_rad) * x + np.cos(angle_rad) * y


def _frame(untouched: np.ndarray, seed: int = 0) -> np.ndarray:
    """The tactile frame of a flat press with the gel untouched where ``untouched`` is set."""
    height = np.where(untouched, 0.0, PRESS_M).astype(np.float32)
    return RENDERER.render(height, np.random.default_rng(seed))


def _strip(offset_m: float, width_m: float, angle_rad: float) -> np.ndarray:
    return np.abs(_across_m(angle_rad) - offset_m) <= width_m / 2


@pytest.mark.parametrize("width_mm, angle_deg, offset_mm",
                         [(4.0, 0.0, 0.0), (6.0, 8.0, -0.5), (8.0, 90.0, 1.0), (6.0, 135.0, 0.0)])
def test_a_wide_gaps_strip_lies_between_its_walls(width_mm, angle_deg, offset_mm):
    """The strip found is the gap: IoU with the untouched gel over 0.95, and each wall (the
    strip's edge along any line across it) within 0.2 mm of the gap's."""
    gap = _strip(offset_mm * 1e-3, width_mm * 1e-3, np.radians(angle_deg))
    found = wide_gap_mask(_frame(gap, seed=int(width_mm)), WideGapConfig())
    assert (found & gap).sum() / (found | gap).sum() > 0.95
    across_m = _across_m(np.radians(angle_deg)) - offset_mm * 1e-3
    # Where the strip is found across the gap, gel-plane metres from the gap's centreline.
    # (The picture is magnified by the press, Z_c / (Z_c − δ) = 1.5 %: up to 0.06 mm at a wall.)
    assert abs(across_m[found].min() + width_mm * 1e-3 / 2) < 0.0002
    assert abs(across_m[found].max() - width_mm * 1e-3 / 2) < 0.0002


def test_a_gap_the_network_sees_a_part_edge_and_a_flat_press_give_no_strip():
    """Each is seen as what it is — two walls 2 mm apart (under ``min_width_mm``), one wall, none
    — and none bounds a strip."""
    config = WideGapConfig()
    narrow = _strip(0.0, 0.002, 0.2)
    edge = _across_m(0.0) > 0.002                                  # the pad hangs over an edge
    for untouched, walls in ((narrow, 2), (edge, 0), (np.zeros_like(edge), 0)):
        frame = _frame(untouched)
        assert len(find_walls(frame, config)) == walls
        assert not wide_gap_mask(frame, config).any()


def test_the_ridge_between_two_cracks_and_a_raised_strip_are_not_a_gap():
    """Walls whose gel falls away from each other, or with another wall between them, bound
    part, not a gap: two 1.5 mm cracks 6 mm apart (the ridge between them is pressed: four
    walls), and a pressed 5 mm ridge with the gel untouched on both sides (two walls)."""
    two_cracks = _strip(-0.003, 0.0015, 0.1) | _strip(0.003, 0.0015, 0.1)
    ridge = ~_strip(0.0, 0.005, 0.1)
    for untouched, walls in ((two_cracks, 4), (ridge, 2)):
        frame = _frame(untouched)
        assert len(find_walls(frame, WideGapConfig())) == walls
        assert not wide_gap_mask(frame, WideGapConfig()).any()


def test_a_gap_whose_walls_bend_within_the_view_is_left_to_the_network():
    """A 5 mm gap whose centreline bows 0.5 mm within the view: its walls are not straight
    lines (``STRAIGHT_PX``; a strip between lines would leave them by ±0.25 mm), while one
    bowing 0.2 mm is still found."""
    K = webcam_K()
    x_m = (np.arange(GELSIGHT.image_width_px) - K[0, 2]) / K[0, 0] * GELSIGHT.Z_c_m
    for bow_m, found in ((0.0005, False), (0.0002, True)):
        centre_m = bow_m * np.cos(np.pi * x_m / GELSIGHT.view_width_m)
        bent = np.abs(_across_m(0.0) - centre_m[None, :]) <= 0.0025
        assert wide_gap_mask(_frame(bent), WideGapConfig()).any() == found


def test_the_strip_is_reproducible_and_can_be_switched_off():
    frame = _frame(_strip(0.0, 0.006, 0.0))
    assert wide_gap_mask(frame, WideGapConfig()).any()
    np.testing.assert_array_equal(wide_gap_mask(frame, WideGapConfig()),
                                  wide_gap_mask(frame.copy(), WideGapConfig()))
    assert not wide_gap_mask(frame, WideGapConfig(enabled=False)).any()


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
    with pytest.raises(ScenarioError, match="wide_gaps.min_span"):
        load_scenario(data="wide_gaps: {min_span: 1.5}")
    with pytest.raises(ScenarioError, match="wide_gaps.enabled"):
        load_scenario(data="wide_gaps: {enabled: 3}")
    assert load_scenario(data="wide_gaps: {min_width_mm: 4.0}").wide_gaps.min_width_mm == 4.0


def test_a_strip_ends_where_its_gap_ends():
    """A 5 mm gap ending 5 mm right of the view's centre (its walls span 86 % of the view):
    found, and the strip stops within a stretch (0.7 mm) of the gap's end instead of running on
    to the view's border."""
    K = webcam_K()
    x_m = (np.arange(GELSIGHT.image_width_px) - K[0, 2]) / K[0, 0] * GELSIGHT.Z_c_m
    end_m = 0.005
    gap = _strip(0.0, 0.005, 0.0) & (x_m[None, :] <= end_m)
    found = wide_gap_mask(_frame(gap), WideGapConfig())
    assert (found & gap).sum() / gap.sum() > 0.95
    columns = np.nonzero(found.any(axis=0))[0]
    assert abs(x_m[columns.max()] - end_m) < 0.0008


def test_the_strip_replaces_the_networks_marks_along_it_and_keeps_the_rest():
    """A strip the network missed replaces its marks along the strip's walls (the rims read as
    crack edges) and keeps its marks elsewhere; a strip the network covers leaves its mask as
    it is; no strip, no change."""
    strip = np.zeros((100, 200), bool)
    strip[40:60, :] = True
    rims = np.zeros_like(strip)
    rims[36:40, :] = rims[60:64, :] = True
    far = np.zeros_like(strip)
    far[:5, 150:] = True                            # a crack 35 px (0.8 mm) from the strip
    np.testing.assert_array_equal(with_wide_gaps(rims | far, strip), strip | far)
    sees = np.zeros_like(strip)
    sees[37:63, :] = True                           # the network's own, 3 px wider each side
    np.testing.assert_array_equal(with_wide_gaps(sees | far, strip), sees | far)
    np.testing.assert_array_equal(with_wide_gaps(rims, np.zeros_like(strip)), rims)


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
