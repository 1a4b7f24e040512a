"""``drake-crack make-dataset vision``: RGB images of random cracked structures from the station's
camera, with ground-truth crack masks at the camera's resolution.

Sample ``k`` of a data set uses seed ``first_seed + k`` for everything it draws (structure, lights,
poses, shadows, sensor noise), so a sample is the same whenever and wherever it is made, and a
data set can be extended or resumed. Seeds start at 100 000, far from the seeds that drew the 10
default structures (1–21), so no default structure is ever a training sample.

As in the paper, training structures hold real cracks only: painted fakes stay a true test.

Domain randomisation per sample: 1–3 lights (directional or point, direction, intensity, colour);
print colour, mottling and stains (the random structure's own); table shade; camera pose jitter;
structure position and yaw; and, with probability ``shadow_probability``, shadow-casting boxes above
the camera that throw shadows across the part.

Layout: ``images/<seed>.png`` (RGB), ``masks/<seed>.png`` (0 / 255), ``meta/<seed>.json``
(the sample's settings and the part's bounding box in the image), ``specs/<seed>.yaml``. A sample
is complete when its meta file exists (written last, atomically).
"""

from __future__ import annotations

import copy
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from drake_crack.scenario import LightConfig, OccluderConfig, Scenario, load_scenario
from drake_crack.station.capture import capture_rgbd
from drake_crack.structures.spec import RandomSpecRanges, random_spec
from drake_crack.sweep import run_jobs
from drake_crack.vision.errors import DatasetError
from drake_crack.vision.labels import camera_labels

FIRST_SEED = 100_000
RECYCLE_EVERY = 40


@dataclass(frozen=True)
class VisionRandomization:
    """Ranges of the domain randomisation (metres, degrees; colours 0..1)."""

    n_lights: tuple[int, int] = (1, 3)
    light_elevation_deg: tuple[float, float] = (35.0, 90.0)
    light_intensity: tuple[float, float] = (0.35, 1.0)
    light_tint: float = 0.12
    point_light_probability: float = 0.3
    camera_position_jitter_m: float = 0.03
    look_at_jitter_m: float = 0.015
    image_up_jitter_deg: float = 15.0
    structure_position_jitter_m: float = 0.02
    structure_yaw_deg: float = 20.0
    table_gray: tuple[float, float] = (0.12, 0.55)
    shadow_probability: float = 0.5
    max_occluders: int = 2


def _unit(v) -> list[float]:
    v = np.asarray(v, float)
    return (v / np.linalg.norm(v)).tolist()


def randomized_scenario(base: Scenario, seed: int, spec_path: Path,
                        ranges: VisionRandomization = VisionRandomization()) -> Scenario:
    """A copy of ``base`` with the structure at ``spec_path`` and everything else drawn from seed."""
    rng = np.random.default_rng([seed, 0x715])
    s = copy.deepcopy(base)
    s.random_seed = seed
    s.structure.spec = str(spec_path)
    s.structure.position_xy_m = (np.asarray(base.structure.position_xy_m) + rng.uniform(
        -ranges.structure_position_jitter_m, ranges.structure_position_jitter_m, 2)).tolist()
    s.structure.yaw_deg = float(rng.uniform(-ranges.structure_yaw_deg, ranges.structure_yaw_deg))
    gray = rng.uniform(*ranges.table_gray)
    s.table.color = np.clip(gray * np.array([1.0, 0.96, 0.9]) + rng.normal(0, 0.02, 3),
                            0, 1).tolist()
    cam = s.camera
    cam.position_m = (np.asarray(cam.position_m) + rng.uniform(
        -ranges.camera_position_jitter_m, ranges.camera_position_jitter_m, 3)).tolist()
    cam.look_at_m = (np.asarray(cam.look_at_m) + rng.uniform(
        -ranges.look_at_jitter_m, ranges.look_at_jitter_m, 3) * [1, 1, 0]).tolist()
    roll = np.deg2rad(rng.uniform(-ranges.image_up_jitter_deg, ranges.image_up_jitter_deg))
    cam.image_up_W = [-np.sin(roll), np.cos(roll), 0.0]
    lights = []
    for _ in range(int(rng.integers(ranges.n_lights[0], ranges.n_lights[1] + 1))):
        elevation = np.deg2rad(rng.uniform(*ranges.light_elevation_deg))
        azimuth = rng.uniform(-np.pi, np.pi)
        towards = np.array([np.cos(elevation) * np.cos(azimuth),
                            np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        color = np.clip(1.0 + rng.uniform(-ranges.light_tint, ranges.light_tint, 3), 0, 1)
        if rng.random() < ranges.point_light_probability:
            target = np.array([*s.structure.position_xy_m, 0.0])
            lights.append(LightConfig(type="point", frame="world",
                                      position=(target + 0.6 * towards).tolist(),
                                      intensity=float(rng.uniform(*ranges.light_intensity)),
                                      color=color.tolist()))
        else:
            lights.append(LightConfig(type="directional", frame="world",
                                      direction=_unit(-towards),
                                      intensity=float(rng.uniform(*ranges.light_intensity)),
                                      color=color.tolist()))
    cam.lights = lights
    cam.cast_shadows = bool(rng.random() < ranges.shadow_probability)
    s.occluders = []
    sun = next((l for l in lights if l.type == "directional"), None)
    if cam.cast_shadows and sun is not None:
        for _ in range(int(rng.integers(1, ranges.max_occluders + 1))):
            # A box above the camera (so the camera cannot see it) on the line from a point of
            # the part towards the light: its shadow falls across the part.
            target = np.array([*s.structure.position_xy_m, 0.0]) + rng.uniform(-0.05, 0.05, 3) * [
                1, 1, 0]
            to_light = -np.asarray(sun.direction)
            height = rng.uniform(cam.position_m[2] + 0.05, cam.position_m[2] + 0.25)
            center = target + to_light * (height / to_light[2])
            s.occluders.append(OccluderConfig(
                size_m=[rng.uniform(0.01, 0.06), rng.uniform(0.1, 0.4), 0.01],
                position_m=center.tolist(), rpy_deg=[0.0, 0.0, float(rng.uniform(0, 180))],
                color=[0.2, 0.2, 0.2]))
    return s


def _atomic_write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def make_sample(out: Path, seed: int, base: Scenario,
                ranges: RandomSpecRanges = RandomSpecRanges()) -> None:
    """Renders sample ``seed`` into ``out`` (its structure drawn from ``ranges``); does nothing
    when it is already complete."""
    meta_path = out / "meta" / f"{seed}.json"
    if meta_path.exists():
        return
    spec = random_spec(seed, name=f"v{seed}", with_fakes=False, ranges=ranges)
    spec_path = out / "specs" / f"{seed}.yaml"
    spec_path.write_text(spec.to_yaml())
    scenario = randomized_scenario(base, seed, spec_path)
    capture = capture_rgbd(scenario, with_depth=False)
    labels = camera_labels(capture.info, capture.rgb.shape[:2])
    cv2.imwrite(str(out / "images" / f"{seed}.png"), cv2.cvtColor(capture.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(out / "masks" / f"{seed}.png"), labels.real.astype(np.uint8) * 255)
    _atomic_write_json(meta_path, {
        "seed": seed, "structure": spec.name, "roi_box": list(labels.roi_box()),
        "crack_pixels": int(labels.real.sum()),
        "camera": {"position_m": scenario.camera.position_m,
                   "look_at_m": scenario.camera.look_at_m,
                   "cast_shadows": scenario.camera.cast_shadows,
                   "lights": [asdict(l) for l in scenario.camera.lights]},
        "occluders": len(scenario.occluders)})


def sample_job(out: str, seed: int, scenario_path: str | None,
               ranges: RandomSpecRanges) -> None:
    """One sample as a sweep job (``drake_crack.sweep``)."""
    make_sample(Path(out), seed, load_scenario(scenario_path), ranges)


def make_vision_dataset(out_dir: str | Path, n: int, first_seed: int = FIRST_SEED,
                        scenario_path: str | None = None, workers: int = 1,
                        ray_address: str | None = None,
                        ranges: RandomSpecRanges = RandomSpecRanges()) -> Path:
    """Makes (or completes) ``n`` samples with seeds ``first_seed … first_seed + n − 1``, as
    sweep jobs (``drake_crack.sweep``: in this process, or on Ray with ``workers`` /
    ``ray_address``). A sample that fails is reported (``failed/<seed>.txt``) and the others
    go on."""
    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed <= 21:
        raise DatasetError(f"first_seed (--first-seed): {first_seed!r} overlaps the seeds of the "
                           "default structures (1–21); use a larger one (default 100000)")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise DatasetError(f"n (--n): must be an integer >= 1, got {n!r}")
    out = Path(out_dir)
    for sub in ("images", "masks", "meta", "specs"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    seeds = [first_seed + k for k in range(n)]
    todo = [s for s in seeds if not (out / "meta" / f"{s}.json").exists()]
    # Each render leaves some 30–50 MB behind in the process (500 images in one process ran a
    # 24 GiB machine out of memory): worker processes are replaced every RECYCLE_EVERY images.
    results = run_jobs(sample_job, [(str(s), {"out": str(out.resolve()), "seed": s,
                                              "scenario_path": scenario_path,
                                              "ranges": ranges}) for s in todo],
                       workers=workers, ray_address=ray_address, desc="vision samples",
                       unit="img", recycle_every=RECYCLE_EVERY)
    failures = []
    for key, result in results.items():
        if not result.ok:
            last = result.error.strip().splitlines()[-1]
            (out / "failed").mkdir(exist_ok=True)
            (out / "failed" / f"{key}.txt").write_text(result.error)
            failures.append(f"{key}: {last}")
    _atomic_write_json(out / "dataset.json", {
        "kind": "vision", "first_seed": first_seed, "n": n,
        "complete": n - len(failures), "failed": failures,
        "randomization": asdict(VisionRandomization()), "structure_ranges": asdict(ranges),
        "scenario": scenario_path or "diagrams/sim_default.yaml"})
    return out
