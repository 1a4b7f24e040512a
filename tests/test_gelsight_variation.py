"""A real sensor's variations on synthesised GelSight frames (``station.gelsight_variation``), the
data set that carries them, and models that read difference images."""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
import torch

from drake_crack.station.gelsight import GELSIGHT
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.station.gelsight_variation import (NO_VARIATION, FrameVariation,
                                                    SensorVariationConfig, difference_image,
                                                    draw_frame, draw_unit, finish,
                                                    marker_centres_px, reference_frame,
                                                    render_varied)

SHAPE = (GELSIGHT.image_height_px, GELSIGHT.image_width_px)


def _pressed() -> np.ndarray:
    """A flat press with a 1 mm gap across the view."""
    h = np.full(SHAPE, 3e-4, np.float32)
    h[220:265] = 0.0
    return h


def _frame_of(config: SensorVariationConfig, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    unit = draw_unit(config, rng)
    frame = draw_frame(config, rng)
    return render_varied(TactileRenderer(unit.render, seed=seed), unit, frame, _pressed(),
                         np.random.default_rng([seed, 1]))


def test_every_variation_is_reproducible_from_its_seed():
    everything = SensorVariationConfig(marker_share=1.0, wear_share=1.0, dent_share=1.0,
                                       jpeg_share=1.0)
    first, again, other = (_frame_of(everything, s) for s in (3, 3, 4))
    np.testing.assert_array_equal(first, again)
    assert np.abs(first.astype(int) - other).mean() > 2.0


@pytest.mark.parametrize("switch", ["markers", "wear", "jpeg", "exposure", "leds", "background"])
def test_each_variation_switches_off(switch):
    """With everything off the frame is the plain renderer's; switching one on changes it, and
    its draw says it is there."""
    on = {"markers": dict(marker_share=1.0), "wear": dict(wear_share=1.0, dent_share=1.0),
          "jpeg": dict(jpeg_share=1.0), "exposure": dict(exposure=(0.7, 0.8), white_balance=0.1),
          "leds": dict(led_color_jitter=0.2, led_intensity=(0.6, 0.8)),
          "background": dict(background_gain=0.15)}[switch]
    plain = TactileRenderer(seed=5).render(_pressed(), np.random.default_rng([5, 1]))
    np.testing.assert_array_equal(_frame_of(NO_VARIATION, 5), plain)
    config = replace(NO_VARIATION, **on)
    rng = np.random.default_rng(5)
    unit, frame = draw_unit(config, rng), draw_frame(config, rng)
    present = {"markers": len(unit.markers_px) > 0,
               "wear": bool(np.abs(unit.wear).max() > 0) and unit.dent is not None,
               "jpeg": frame.jpeg_quality is not None, "exposure": frame.exposure < 0.81,
               "leds": unit.render.light_colors != TactileRenderer().params.light_colors,
               "background": float(np.ptp(unit.background)) > 0.01}[switch]
    assert present
    assert np.abs(_frame_of(config, 5).astype(int) - plain).max() > 10


def _dot_centroids(image: np.ndarray) -> np.ndarray:
    dark = (cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) < 60).astype(np.uint8)
    n, _, stats, centroids = cv2.connectedComponentsWithStats(dark)
    keep = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] > 4
            and 20 < centroids[k, 0] < SHAPE[1] - 20 and 20 < centroids[k, 1] < SHAPE[0] - 20]
    return centroids[keep]


def test_marker_dots_move_with_a_shear_applied_to_the_gel():
    config = replace(NO_VARIATION, marker_share=1.0)
    unit = draw_unit(config, np.random.default_rng(2))
    grey = np.full(SHAPE + (3,), 170, np.uint8)
    rest = FrameVariation((0.0, 0.0), 0.0, 1.0, (1.0, 1.0, 1.0), None)
    sheared = replace(rest, shear_px=(4.5, -3.0))
    before, after = (_dot_centroids(finish(grey, unit, f)) for f in (rest, sheared))
    assert len(before) > 50
    # Each dot's nearest dot after the shear is it, moved by the shear (to a tenth of a pixel).
    moved = before + [4.5, -3.0]
    nearest = np.linalg.norm(after[None] - moved[:, None], axis=2).min(axis=1)
    assert np.median(nearest) < 0.1 and np.percentile(nearest, 95) < 0.3
    np.testing.assert_allclose(marker_centres_px(unit, sheared) - marker_centres_px(unit, rest),
                               np.tile([4.5, -3.0], (len(unit.markers_px), 1)))


def test_the_difference_against_the_reference_frame_keeps_the_crack_and_drops_the_sensor():
    """The same press on two differently built sensors: their raw frames differ far more than
    their difference images, and the gap stands out in the difference."""
    frames = []
    for seed in (11, 12):
        config = replace(SensorVariationConfig(), marker_share=0.0, jpeg_share=0.0)
        rng = np.random.default_rng(seed)
        unit, frame = draw_unit(config, rng), draw_frame(config, rng)
        renderer = TactileRenderer(unit.render, seed=seed)
        image = render_varied(renderer, unit, frame, _pressed(), np.random.default_rng(seed))
        reference = reference_frame(renderer, unit, frame, np.random.default_rng([seed, 2]))
        frames.append((image, difference_image(image, reference)))
    raw = np.abs(frames[0][0].astype(int) - frames[1][0]).mean()
    diff = np.abs(frames[0][1].astype(int) - frames[1][1]).mean()
    assert diff < raw / 2
    gap = np.abs(frames[0][1][225:260].astype(int) - 128).mean()
    flat = np.abs(frames[0][1][60:160].astype(int) - 128).mean()
    assert gap > 4 * flat
    with pytest.raises(ValueError):
        difference_image(frames[0][0], frames[0][0][:10])


def test_a_difference_image_model_refuses_a_raw_frame(tmp_path):
    from drake_crack.tactile.segmenter import TactileSegmentation
    from drake_crack.vision.errors import WeightsError
    from drake_crack.vision.model import SegmentationModelConfig, build_model, save_weights

    config = SegmentationModelConfig(input="difference", input_scale=0.25)
    path = save_weights(build_model(config), config, tmp_path / "diff.safetensors", "tactile")
    segmentation = TactileSegmentation(path)
    frame = np.full(SHAPE + (3,), 120, np.uint8)
    with pytest.raises(WeightsError, match="reads difference images"):
        segmentation.segment(frame)
    assert segmentation.segment(frame, frame).shape == SHAPE
    bad = replace(config, input="depth")
    save_weights(build_model(config), bad, tmp_path / "bad.safetensors", "tactile")
    with pytest.raises(WeightsError, match="input must be one of"):
        TactileSegmentation(tmp_path / "bad.safetensors")


def test_a_labelled_folder_is_read_against_its_references_by_a_difference_model(tmp_path):
    """``eval tactile --images``: each image is read against ``references/<stem>.png`` beside
    the images folder; without one, a one-line error naming the missing file."""
    from drake_crack.vision.errors import DatasetError
    from drake_crack.vision.evaluate_folder import evaluate_folder
    from drake_crack.vision.model import SegmentationModelConfig, build_model, save_weights

    config = SegmentationModelConfig(input="difference", input_scale=0.25)
    model = build_model(config)
    torch.nn.init.zeros_(model.segmentation_head[0].weight)
    with torch.no_grad():
        model.segmentation_head[0].bias.copy_(torch.tensor([0.0, -5.0]))   # no crack anywhere
    path = save_weights(model, config, tmp_path / "diff.safetensors", "tactile")
    for folder in ("images", "masks", "references"):
        (tmp_path / folder).mkdir()
    frame = np.full(SHAPE + (3,), 120, np.uint8)
    cv2.imwrite(str(tmp_path / "images" / "a.png"), frame)
    cv2.imwrite(str(tmp_path / "masks" / "a.png"), np.zeros(SHAPE, np.uint8))
    with pytest.raises(DatasetError, match=r"references/a\.png: no reference frame"):
        evaluate_folder(path, tmp_path / "images", tmp_path / "masks", "tactile")
    cv2.imwrite(str(tmp_path / "references" / "a.png"), frame)
    result = evaluate_folder(path, tmp_path / "images", tmp_path / "masks", "tactile")
    assert result["calibrated"]["precision"] == 1.0


@pytest.mark.parametrize("varied", [True, False], ids=["varied", "plain"])
def test_a_data_set_splits_by_structure_and_writes_each_images_reference(tmp_path, varied):
    from drake_crack.tactile.dataset import VARIED, TactileDatasetParams, make_tactile_dataset

    params = replace(VARIED if varied else TactileDatasetParams(), structures=2,
                     touches_per_structure=3, edge_touches=1)
    out = make_tactile_dataset(tmp_path / "tactile", params)
    seeds = {}
    for side in ("train", "test"):
        stems = sorted(p.stem for p in (out / side / "images").iterdir())
        assert stems and all((out / side / "references" / f"{s}.png").exists() for s in stems)
        seeds[side] = {json.loads((out / side / "meta" / f"{s}.json").read_text())
                       ["structure_seed"] for s in stems}
        assert seeds[side] == {int(s.split("_")[0]) for s in stems}
    assert seeds["train"] and seeds["test"] and not seeds["train"] & seeds["test"]
    if not varied:
        # The plain sensor's reference: its frame with the pad in the air.
        stem = stems[0]
        reference = cv2.imread(str(out / "test" / "references" / f"{stem}.png"))[..., ::-1]
        seed, i = map(int, stem.split("_"))
        assert np.array_equal(reference, TactileRenderer().render(
            np.zeros(SHAPE, np.float32), np.random.default_rng([seed, i, 0x2EF])))
        return
    summary = json.loads((out / "dataset.json").read_text())
    assert summary["params"]["variation"]["marker_share"] == VARIED.variation.marker_share


def test_the_diagram_segmenter_reads_the_sensor_reference_for_a_difference_model(tmp_path):
    """In the Diagram a difference model segments each frame against the station's
    ``gelsight.reference_image`` (here fixed); without that input connected it says so."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    from drake_crack.motion.touch_log import TouchLog, TouchRecord
    from drake_crack.tactile.segmenter import TactileCrackSegmenter, TactileSegmentation
    from drake_crack.vision.errors import WeightsError
    from drake_crack.vision.model import SegmentationModelConfig, build_model, save_weights

    class Recorded(TactileSegmentation):
        def segment_with_one_wall(self, image, reference=None):
            seen.append((image, reference))
            return super().segment_with_one_wall(image, reference)

    seen = []
    config = SegmentationModelConfig(input="difference", input_scale=0.25)
    segmentation = Recorded(save_weights(build_model(config), config,
                                         tmp_path / "diff.safetensors", "tactile"))
    renderer = TactileRenderer()
    frame = renderer.render(_pressed(), np.random.default_rng(1))
    reference = renderer.render(np.zeros(SHAPE, np.float32), np.random.default_rng(2))
    record = TouchRecord(index=0, target_id=0, edge=0, label="crack", reason="force",
                         force_N=5.0, t_start_s=0.0, t_contact_s=0.0, t_end_s=0.0, wall_s=0.0,
                         q=np.zeros(6), X_WE=np.eye(4), X_WF_target=np.eye(4),
                         wrench_W=np.zeros(6), image=frame)
    system = TactileCrackSegmenter(segmentation, 0.01, frame.shape)
    context = system.CreateDefaultContext()
    system.GetInputPort("touch_log").FixValue(context, AbstractValue.Make(TouchLog((record,))))
    with pytest.raises(WeightsError, match="gelsight_reference input is not connected"):
        Simulator(system, context).Initialize()
    context = system.CreateDefaultContext()
    system.GetInputPort("touch_log").FixValue(context, AbstractValue.Make(TouchLog((record,))))
    system.GetInputPort("gelsight_reference").FixValue(context, AbstractValue.Make(reference))
    Simulator(system, context).AdvanceTo(0.02)
    assert len(system.GetOutputPort("tactile_results").Eval(context).results) == 1
    images = [image for image, _ in seen]
    assert any(image is frame for image in images)
    assert all(np.array_equal(ref, reference) for _, ref in seen)


def test_a_tilted_shallow_press_labels_no_crack_where_the_gel_does_not_reach():
    """The label keeps only pixels whose undeformed gel point lies below the top face: all of
    a level press, none of a hovering pad, and of a 0.14 mm press tilted 3° about the view's
    x axis the rows up to where the gel plane meets the surface (depth / tan 3° = 2.67 mm past
    the centre)."""
    from pydrake.math import RigidTransform, RollPitchYaw

    from drake_crack.station.gelsight import webcam_K
    from drake_crack.tactile.dataset import within_reach

    K, Z_c = webcam_K(GELSIGHT), GELSIGHT.Z_c_m

    def reach(depth_m: float, tilt_rad: float = 0.0) -> np.ndarray:
        # The webcam looks down (its z along −z_S), the gel's centre ``depth_m`` past the face.
        R_SC = RollPitchYaw(np.pi + tilt_rad, 0.0, 0.0).ToRotationMatrix()
        p_SC = np.array([0.0, 0.0, -depth_m]) - Z_c * R_SC.col(2)
        return within_reach(RigidTransform(R_SC, p_SC).inverse(), K, SHAPE, Z_c)

    assert reach(0.0002).all() and not reach(-0.0001).any()
    tilted = reach(0.00014, np.deg2rad(3.0))
    rows = tilted.mean(axis=1)
    assert set(np.unique(rows)) == {0.0, 1.0}           # whole rows: the tilt is about x
    boundary_m = 0.00014 / np.tan(np.deg2rad(3.0))
    expected = (GELSIGHT.view_height_m / 2 + boundary_m) / GELSIGHT.view_height_m
    assert tilted.mean() == pytest.approx(expected, abs=0.01)


def test_the_part_mask_is_where_the_view_sees_the_parts_top_face():
    """A webcam looking down at the middle of the part's +x edge sees the part in the columns
    left of the edge and nothing past it; one over the middle sees the part everywhere."""
    from pydrake.math import RigidTransform, RollPitchYaw

    from drake_crack.station.gelsight import webcam_K
    from drake_crack.tactile.dataset import part_mask

    K, size_m = webcam_K(GELSIGHT), (0.12, 0.08)
    R_SC = RollPitchYaw(np.pi, 0.0, 0.0).ToRotationMatrix()      # x along x_S, looking down

    def seen(x_m: float) -> np.ndarray:
        p_SC = np.array([x_m, 0.0, GELSIGHT.Z_c_m])
        return part_mask(RigidTransform(R_SC, p_SC).inverse(), K, SHAPE, size_m)

    assert seen(0.0).all()
    edge = seen(0.06)
    edge_col = K[0, 2]
    assert edge[:, : int(edge_col) - 1].all() and not edge[:, int(edge_col) + 2:].any()
    past = seen(0.06 + 0.25 * GELSIGHT.view_width_m)
    assert past.mean() == pytest.approx(0.25, abs=0.01)


def test_a_data_set_marks_what_lies_past_the_part_and_adds_it_to_an_old_one(tmp_path):
    """Every image gets ``parts/``: the cracks all lie on the part, a view over the part's edge
    has pixels past it. A data set rendered before ``parts/`` existed (here: the folder
    removed) gets the same masks from its meta on the next run, nothing rendered again."""
    import shutil

    from drake_crack.tactile.dataset import TactileDatasetParams, make_tactile_dataset

    params = TactileDatasetParams(structures=2, touches_per_structure=2, edge_touches=2)
    out = make_tactile_dataset(tmp_path / "tactile", params)
    parts, rendered = {}, {}
    for side in ("train", "test"):
        for image in (out / side / "images").iterdir():
            part = cv2.imread(str(out / side / "parts" / image.name), cv2.IMREAD_GRAYSCALE) > 0
            mask = cv2.imread(str(out / side / "masks" / image.name), cv2.IMREAD_GRAYSCALE) > 0
            assert not (mask & ~part).any(), image.name
            parts[side, image.name], rendered[side, image.name] = part, image.stat().st_mtime_ns
    # The last two touches of each structure hang over its edge.
    edge_views = [k for k in parts if int(k[1].split("_")[1][:3]) >= max(
        int(n.split("_")[1][:3]) for s, n in parts if n.split("_")[0] == k[1].split("_")[0]) - 1]
    assert edge_views and all(not parts[k].all() for k in edge_views)
    assert any(parts[k].all() for k in parts if k not in edge_views)
    for side in ("train", "test"):
        shutil.rmtree(out / side / "parts")
    make_tactile_dataset(out, params)
    for (side, name), part in parts.items():
        again = cv2.imread(str(out / side / "parts" / name), cv2.IMREAD_GRAYSCALE) > 0
        assert np.array_equal(again, part), name
        assert (out / side / "images" / name).stat().st_mtime_ns == rendered[side, name]
