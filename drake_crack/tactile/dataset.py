"""``drake-crack make-dataset tactile``: GelSight images of random structures following the
paper's protocol — grid touches with several sensor rotations — with ground-truth crack masks.

Structures use seeds from 200 000 (disjoint from the defaults and from the vision data). They may
carry painted fakes: under the pad those are flat, so they are true negatives here. Each structure
is touched on a grid (the passive raster) at every rotation, at a random press depth; of those
touches ``touches_per_structure`` are rendered, ``empty_share`` of them with no real crack in
view, plus ``edge_touches`` with the view over the part's edge (labelled as no crack: the edge
of a specimen is not a crack, and an inspector touching near one must not report it). With
``spec_dir`` (``--structures DIR``) the specs in that folder are touched the same way after the
procedural ones — e.g. ``make-photo-structures``' parts, whose cracks are real crack outlines.
The split is by structure, as in the paper (370 / 174 of 544): the first ``train_fraction`` of
the procedural structures, and of the folder's, go to ``train/``, the rest to ``test/``.

Ground truth: the real cracks' gap regions, projected into the webcam image from the true webcam
pose at the pressed surface's depth — what the webcam sees, the same perspective the image
synthesis applies. Each image's no-contact reference frame (the same sensor, the pad in the air)
goes to ``references/``, for models that read a frame against it (``model.input: difference``).
``parts/`` holds where the view sees the part's top face (``part_mask``): past the part's edge the
gel hangs free exactly as over a crack whose other wall is out of view, so the frame alone cannot
tell the two apart (the inspection tells them apart by the part's outline,
``tactile.reconstructor``); ``eval tactile`` scores the network on the part too, and training
can leave those pixels out (``DataSource.ignore_off_part``). A data set rendered before
``parts/`` existed gets them from its meta on the next ``make-dataset`` run (nothing re-rendered).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from drake_crack.motion.passive_scan import PassiveScanParams, passive_targets
from drake_crack.scenario import load_scenario
from drake_crack.station.gelsight import GELSIGHT, GelSightGeometry, webcam_K
from drake_crack.station.info import X_WS as structure_X_WS
from drake_crack.geometry import polygon_mask
from drake_crack.structures.spec import RandomSpecRanges, load_spec, random_spec, spec_files
from drake_crack.sweep import run_jobs
from drake_crack.tactile.probe import KinematicProbe
from drake_crack.station.gelsight_image import TactileRenderer
from drake_crack.station.gelsight_variation import (SensorVariationConfig, draw_frame, draw_unit,
                                                    reference_frame, render_varied)

FIRST_SEED = 200_000


@dataclass(frozen=True)
class TactileDatasetParams:
    structures: int = 24
    train_fraction: float = 2.0 / 3.0
    press_depth_m: tuple[float, float] = (0.00015, 0.0006)
    touches_per_structure: int = 30
    empty_share: float = 0.15             # of the touches, those whose view holds no crack
    # Touches over the part's edge, which the gel feels as a step on one side: not a crack.
    edge_touches: int = 6
    edge_offset_m: tuple[float, float] = (-0.004, 0.002)   # view centre from the edge, inward −
    grid_overlap: float = 0.0
    yaw_deg: tuple[float, ...] = (0.0, 60.0, 120.0)
    # A real sensor's variations (``station.gelsight_variation``): one sensor unit per structure,
    # a frame's variations per touch. None: every image from the one default sensor, as the
    # shipped rgb model was trained. Either way each image's no-contact reference frame (the
    # same sensor, the pad in the air) goes to ``references/``.
    variation: SensorVariationConfig | None = None
    tilt_deg: float = 0.0                 # presses tilted up to this about the pad's x and y
    # A folder of structure specs touched besides the procedural structures, e.g. real crack
    # outlines from ``make-photo-structures``; split by structure with ``train_fraction`` too.
    spec_dir: str | None = None
    # What the procedural structures draw from (crack widths among them).
    ranges: RandomSpecRanges = field(default_factory=RandomSpecRanges)


# The data set with a real sensor's variations (issue 22): presses across the GelSight's working
# range of force (3-12 N: 0.14-0.56 mm of gel at its calibrated stiffness), tilted by up to 3°,
# the arm's guarded press on a surface the camera saw a few degrees off (the bench's planned
# contacts: within 2.7° of vertical, hand-eye error included).
VARIED = TactileDatasetParams(
    press_depth_m=tuple(GELSIGHT.press_depth_m(f) for f in GELSIGHT.press_force_range_N),
    variation=SensorVariationConfig(), tilt_deg=3.0)


def webcam_pose(X_WF: RigidTransform, geometry: GelSightGeometry = GELSIGHT) -> RigidTransform:
    """The webcam's pose X_WC for the pad face at X_WF (the truly mounted pad: the probe puts the
    face exactly there)."""
    return X_WF @ geometry.X_GF.inverse() @ geometry.X_GC


def part_mask(X_CS: RigidTransform, K: np.ndarray, shape: tuple[int, int],
              size_m: tuple[float, ...]) -> np.ndarray:
    """The webcam pixels that see the part's top face (the box's top, centred on S, ``size_m``
    its x and y extent in metres); the rest of the view hangs past the part's edge."""
    sx, sy = size_m[0] / 2, size_m[1] / 2
    return polygon_mask([{"exterior": [[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]],
                          "interiors": []}], X_CS, K, shape)


def _write_part(folder: Path, stem: str, part: np.ndarray) -> None:
    (folder / "parts").mkdir(parents=True, exist_ok=True)
    tmp = folder / "parts" / f"{stem}.tmp.png"
    cv2.imwrite(str(tmp), part.astype(np.uint8) * 255)
    os.replace(tmp, folder / "parts" / f"{stem}.png")


def _add_part_masks(folder: Path, seed: int, X_WS: RigidTransform, size_m,
                    geometry: GelSightGeometry) -> None:
    """``parts/`` for structure ``seed``'s images that lack one, from their meta's pad pose."""
    K = webcam_K(geometry)
    shape = (geometry.image_height_px, geometry.image_width_px)
    for meta_path in sorted((folder / "meta").glob(f"{seed}_*.json")):
        if not (folder / "parts" / f"{meta_path.stem}.png").exists():
            X_WF = RigidTransform(np.array(json.loads(meta_path.read_text())["X_WF"]))
            X_CS = webcam_pose(X_WF, geometry).inverse() @ X_WS
            _write_part(folder, meta_path.stem, part_mask(X_CS, K, shape, size_m))


def _write(folder: Path, stem: str, image: np.ndarray, mask: np.ndarray, meta: dict,
           reference: np.ndarray) -> None:
    for sub in ("images", "masks", "meta", "references"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "references" / f"{stem}.png"),
                cv2.cvtColor(reference, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "images" / f"{stem}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "masks" / f"{stem}.png"), mask.astype(np.uint8) * 255)
    tmp = folder / "meta" / f"{stem}.tmp"
    tmp.write_text(json.dumps(meta))
    os.replace(tmp, folder / "meta" / f"{stem}.json")


def _spec_files(params: TactileDatasetParams) -> list[Path]:
    return [] if params.spec_dir is None else spec_files(params.spec_dir, "--structures")


def _split(k: int, params: TactileDatasetParams, n_specs: int) -> str:
    """Structure ``k``'s side: the first ``train_fraction`` of the procedural structures, then
    the same share of the folder's specs, go to train."""
    if k < params.structures:
        return "train" if k < round(params.structures * params.train_fraction) else "test"
    return "train" if k - params.structures < round(n_specs * params.train_fraction) else "test"


def _scenario(seed: int, spec_path: Path):
    scenario = load_scenario()
    scenario.random_seed = seed
    scenario.structure.spec = str(spec_path)
    return scenario


def make_structure_touches(out: Path, k: int, params: TactileDatasetParams,
                           renderer: TactileRenderer) -> int:
    """All touches of structure ``k`` (past ``params.structures``: the folder's specs in sorted
    order); returns how many were kept. A finished structure is not rendered again; its images
    only get the ``parts/`` they lack."""
    seed = FIRST_SEED + k
    specs = _spec_files(params)
    folder = out / _split(k, params, len(specs))
    done_marker = out / "done" / f"{seed}"
    if done_marker.exists():
        spec_path = (out / "specs" / f"{seed}.yaml" if k < params.structures
                     else specs[k - params.structures].resolve())
        spec = load_spec(spec_path)
        X_WS = structure_X_WS(_scenario(seed, spec_path), spec.thickness_m)
        _add_part_masks(folder, seed, X_WS, spec.size_m, renderer.geometry)
        return int(done_marker.read_text())
    if k < params.structures:
        spec = random_spec(seed, name=f"t{seed}", ranges=params.ranges)
        (out / "specs").mkdir(parents=True, exist_ok=True)
        spec_path = out / "specs" / f"{seed}.yaml"
        spec_path.write_text(spec.to_yaml())
    else:
        spec_path = specs[k - params.structures].resolve()
        spec = load_spec(spec_path)
    probe = KinematicProbe(_scenario(seed, spec_path))
    gt = probe.info.structure.load_ground_truth()
    gaps = [{"exterior": r["exterior"], "interiors": r["interiors"]} for r in gt["gap_regions"]]
    rng = np.random.default_rng([seed, 0x7AC])
    targets = passive_targets(spec.size_m, probe.info.X_WS,
                              PassiveScanParams(overlap=params.grid_overlap,
                                                yaw_deg=params.yaw_deg)).targets
    shape = (renderer.geometry.image_height_px, renderer.geometry.image_width_px)
    K = webcam_K(renderer.geometry)

    def label(X_CS: RigidTransform) -> np.ndarray:
        return polygon_mask(gaps, X_CS, K, shape) & within_reach(X_CS, K, shape,
                                                                 renderer.geometry.Z_c_m)

    candidates = {True: [], False: []}
    for i, target in enumerate(targets):
        depth = rng.uniform(*params.press_depth_m)
        yaw_jitter = np.deg2rad(rng.uniform(-10, 10))
        # Pressing: the pad face goes ``depth`` past the surface along its own z.
        X_WF = target.X_WF @ RigidTransform(RotationMatrix.MakeZRotation(yaw_jitter),
                                            [0.0, 0.0, depth])
        if params.tilt_deg > 0:
            # Its own generator: the data set without tilt draws exactly as before.
            tilt = np.deg2rad(np.random.default_rng([seed, i, 0x711]).uniform(
                -params.tilt_deg, params.tilt_deg, 2))
            X_WF = X_WF @ RigidTransform(RollPitchYaw(tilt[0], tilt[1], 0.0), np.zeros(3))
        X_WC = probe.place(X_WF)
        if X_WC is None:
            continue
        mask = label(X_WC.inverse() @ probe.info.X_WS)
        candidates[bool(mask.any())].append((i, X_WF, depth, mask))
    n_empty = min(len(candidates[False]), round(params.touches_per_structure *
                                                params.empty_share))
    n_crack = min(len(candidates[True]), params.touches_per_structure - n_empty)
    chosen = ([candidates[True][j] for j in rng.choice(len(candidates[True]), n_crack,
                                                         replace=False)] +
              [candidates[False][j] for j in rng.choice(len(candidates[False]), n_empty,
                                                          replace=False)])
    chosen += _edge_touches(probe, spec, label, rng, params, start=len(targets))
    unit = None
    if params.variation is not None:
        # One sensor unit per structure: a structure's touches are one sensor's, as on a robot.
        unit = draw_unit(params.variation, np.random.default_rng([seed, 0x5E5]),
                         renderer.geometry, renderer.params)
        renderer = TactileRenderer(unit.render, renderer.geometry, seed=seed)
    for i, X_WF, depth, mask in chosen:
        probe.place(X_WF)
        noise = np.random.default_rng([seed, i])
        meta = {"structure_seed": seed, "structure": spec.name, "touch": i,
                "press_depth_m": depth,
                "crack_fraction": float(mask.mean()), "X_WF": X_WF.GetAsMatrix4().tolist()}
        reference_rng = np.random.default_rng([seed, i, 0x2EF])
        if unit is None:
            _write(folder, f"{seed}_{i:03d}", renderer.render(probe.height_map(), noise), mask,
                   meta, renderer.render_untouched(reference_rng))
            continue
        frame = draw_frame(params.variation, np.random.default_rng([seed, i, 0xF2]),
                           renderer.geometry)
        image = render_varied(renderer, unit, frame, probe.height_map(), noise)
        reference = reference_frame(renderer, unit, frame, reference_rng)
        meta.update(markers=bool(len(unit.markers_px)), dent=unit.dent is not None,
                    jpeg_quality=frame.jpeg_quality, exposure=frame.exposure)
        _write(folder, f"{seed}_{i:03d}", image, mask, meta, reference)
    _add_part_masks(folder, seed, probe.info.X_WS, spec.size_m, renderer.geometry)
    kept = len(chosen)
    done_marker.parent.mkdir(parents=True, exist_ok=True)
    done_marker.write_text(str(kept))
    return kept


def within_reach(X_CS: RigidTransform, K: np.ndarray, shape: tuple[int, int],
                 Z_c_m: float) -> np.ndarray:
    """The webcam pixels whose undeformed gel point lies below the structure's top face: where
    the gel reaches the surface. A tilted shallow press leaves part of the view short of it, and
    a crack there is not in the frame (the gel is flat) — so it is not in the label either."""
    h, w = shape
    cols, rows = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays_C = np.stack([(cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1],
                       np.ones_like(cols)], axis=-1)
    X_SC = X_CS.inverse()
    z_S = Z_c_m * rays_C @ X_SC.rotation().matrix()[2] + X_SC.translation()[2]
    return z_S < 0.0


def _edge_touches(probe: KinematicProbe, spec, label, rng: np.random.Generator,
                  params: TactileDatasetParams, start: int) -> list:
    """Touches whose view hangs over a random point of the part's edge; ``label`` gives the
    crack mask of a webcam pose (X_CS)."""
    sx, sy = spec.size_m[0] / 2, spec.size_m[1] / 2
    out = []
    for k in range(params.edge_touches):
        side = int(rng.integers(4))
        along = rng.uniform(-0.8, 0.8)
        inward = rng.uniform(*params.edge_offset_m)
        # Side 0..3: +x, −x, +y, −y; the view centre sits ``inward`` inside (<0: outside) it.
        x, y = [(sx - inward, along * sy), (-sx + inward, along * sy),
                (along * sx, sy - inward), (along * sx, -sy + inward)][side]
        depth = rng.uniform(*params.press_depth_m)
        yaw = rng.uniform(0, np.pi)
        X_WF = probe.info.X_WS @ RigidTransform(
            RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeXRotation(np.pi), [x, y, 0.0]
        ) @ RigidTransform([0.0, 0.0, depth])
        X_WC = probe.place(X_WF)
        if X_WC is None:
            continue
        out.append((start + k, X_WF, depth, label(X_WC.inverse() @ probe.info.X_WS)))
    return out


def structure_job(out: str, k: int, params: TactileDatasetParams) -> int:
    """Structure ``k``'s touches as a sweep job (``drake_crack.sweep``)."""
    return make_structure_touches(Path(out), k, params, TactileRenderer())


def make_tactile_dataset(out_dir: str | Path,
                         params: TactileDatasetParams = TactileDatasetParams(),
                         splits: tuple[str, ...] = ("train", "test"), workers: int = 1,
                         ray_address: str | None = None) -> Path:
    """Renders the structures of ``splits`` (finished ones are skipped) as sweep jobs (in this
    process, or on Ray with ``workers`` / ``ray_address``) and writes ``dataset.json`` counting
    what the folder holds, with the structures that failed and why."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_specs = len(_spec_files(params))
    total = params.structures + n_specs
    chosen = [k for k in range(total) if _split(k, params, n_specs) in splits]
    results = run_jobs(structure_job, [(str(FIRST_SEED + k), {"out": str(out.resolve()), "k": k,
                                                              "params": params})
                                       for k in chosen],
                       workers=workers, ray_address=ray_address,
                       desc=f"tactile structures ({', '.join(splits)})", unit="structure")
    failed = {key: r.error.strip().splitlines()[-1] for key, r in results.items() if not r.ok}
    counts = {k: int((out / "done" / f"{FIRST_SEED + k}").read_text())
              for k in range(total) if (out / "done" / f"{FIRST_SEED + k}").exists()}
    summary = {"kind": "tactile", "first_seed": FIRST_SEED, "params": asdict(params),
               **{f"{side}_images": sum(v for k, v in counts.items()
                                        if _split(k, params, n_specs) == side)
                  for side in ("train", "test")},
               "per_structure": {str(FIRST_SEED + k): v for k, v in counts.items()},
               "failed": failed}
    (out / "dataset.json").write_text(json.dumps(summary, indent=1))
    return out
