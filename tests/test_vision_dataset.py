import json

import cv2
import numpy as np
import pytest

from drake_crack.scenario import load_scenario, validate
from drake_crack.vision import dataset
from drake_crack.vision.dataset import FIRST_SEED, make_vision_dataset, randomized_scenario


def test_randomized_scenarios_are_valid_and_vary(tmp_path):
    base = load_scenario()
    scenarios = [randomized_scenario(base, FIRST_SEED + k, tmp_path / "x.yaml") for k in range(8)]
    for s in scenarios:
        validate(s)
        assert 1 <= len(s.camera.lights) <= 3
        assert np.linalg.norm(np.subtract(s.camera.position_m, base.camera.position_m)) < 0.06
    assert len({round(s.camera.position_m[0], 6) for s in scenarios}) == 8
    assert any(s.camera.cast_shadows and s.occluders for s in scenarios)
    # The occluders sit above the camera, where it cannot see them.
    for s in scenarios:
        assert all(o.position_m[2] > s.camera.position_m[2] for o in s.occluders)


def test_dataset_is_deterministic_per_seed_and_resumable(tmp_path, monkeypatch):
    a = make_vision_dataset(tmp_path / "a", 2)
    # A long job renders in worker processes replaced every RECYCLE_EVERY images (the renderer
    # leaks): one image per worker here, the same pixels as in-process.
    monkeypatch.setattr(dataset, "RECYCLE_EVERY", 1)
    b = make_vision_dataset(tmp_path / "b", 2)
    monkeypatch.undo()
    for name in ("images", "masks"):
        for seed in (FIRST_SEED, FIRST_SEED + 1):
            first = cv2.imread(str(a / name / f"{seed}.png"), cv2.IMREAD_UNCHANGED)
            again = cv2.imread(str(b / name / f"{seed}.png"), cv2.IMREAD_UNCHANGED)
            assert np.array_equal(first, again)
    meta = json.loads((a / "meta" / f"{FIRST_SEED}.json").read_text())
    mask = cv2.imread(str(a / "masks" / f"{FIRST_SEED}.png"), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (720, 1280) and meta["crack_pixels"] == int((mask > 0).sum()) > 50
    assert "fakes:" not in (a / "specs" / f"{FIRST_SEED}.yaml").read_text() or \
        "fakes: []" in (a / "specs" / f"{FIRST_SEED}.yaml").read_text()
    # Completing a data set renders only the missing samples.
    stamp = (a / "images" / f"{FIRST_SEED}.png").stat().st_mtime_ns
    make_vision_dataset(tmp_path / "a", 3)
    assert (a / "images" / f"{FIRST_SEED}.png").stat().st_mtime_ns == stamp
    assert (a / "meta" / f"{FIRST_SEED + 2}.json").exists()


def test_dataset_refuses_seeds_of_the_default_structures(tmp_path):
    with pytest.raises(ValueError, match="first_seed"):
        make_vision_dataset(tmp_path, 1, first_seed=6)


def test_dataset_makes_the_same_images_under_either_depth_model(tmp_path):
    """The visual data set is colour only: the camera's depth model neither breaks it nor
    changes its pixels."""
    from drake_crack.paths import DIAGRAMS_DIR

    stereo = make_vision_dataset(tmp_path / "stereo", 1)
    gaussian = make_vision_dataset(tmp_path / "gaussian", 1,
                                   scenario_path=str(DIAGRAMS_DIR / "sim_gaussian_depth.yaml"))
    for name in ("images", "masks"):
        a = cv2.imread(str(stereo / name / f"{FIRST_SEED}.png"), cv2.IMREAD_UNCHANGED)
        b = cv2.imread(str(gaussian / name / f"{FIRST_SEED}.png"), cv2.IMREAD_UNCHANGED)
        assert a is not None and np.array_equal(a, b)
