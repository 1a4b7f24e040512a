"""Structure specs made from a folder of labelled crack photos (``drake-crack
make-photo-structures``): one spec per photo, scaled to the size of our other parts, and on every
second one a painted look-alike cut from another photo of the folder.

The fake is a window of the other photo at the same scale as the part's own photo, so its
cracks are as wide as real ones; the window is the one with the most crack pixels of a few drawn
at random, and it is placed where its cracks keep clear of the real ones. Specs refer to the
photos by paths relative to the spec's folder; the photos are not copied.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity
import yaml

from drake_crack.structures.photo import (PhotoError, drop_specks, join_corners, pixel_polygons,
                                          read_image, read_mask)
from drake_crack.structures.spec import (EDGE_MARGIN_M, PHOTO_FAKE_CLEARANCE_M,
                                         PHOTO_MIN_AREA_M2, RandomSpecRanges, StructureSpec,
                                         StructureSpecError, load_spec, parse_spec)


# The fake is placed this many times the required clearance from the real cracks.
PLACEMENT_SLACK = 1.5


@dataclass(frozen=True)
class PhotoSpecParams:
    """How photos become parts. The long side is the middle of the random parts' length, so a
    photo part is about the size of the paper's (and our other) structures."""

    long_side_m: float = float(np.mean(RandomSpecRanges().size_x_m))
    thickness_m: float = 0.012
    depth_m: float = 0.006
    fake_every: int = 2                 # every second structure (the 2nd, 4th, …) gets a fake
    fake_window: float = 0.4            # the fake's window, as a share of its photo's sides
    fake_windows_tried: int = 8
    placements_tried: int = 300


@dataclass(frozen=True)
class WrittenSpec:
    path: Path
    spec: StructureSpec
    fake_from: str | None               # the stem of the photo the fake comes from
    message: str                        # what the generator did about the fake, one line


def spec_name(stem: str) -> str:
    return "p" + re.sub(r"[^A-Za-z0-9_\-]", "_", stem)


def _fake_window(mask: np.ndarray, params: PhotoSpecParams, rng: np.random.Generator
                 ) -> tuple[int, int, int, int] | None:
    rows, cols = mask.shape
    h, w = max(1, round(rows * params.fake_window)), max(1, round(cols * params.fake_window))
    best, best_count = None, 0
    for _ in range(params.fake_windows_tried):
        r0, c0 = int(rng.integers(0, rows - h + 1)), int(rng.integers(0, cols - w + 1))
        count = int(mask[r0:r0 + h, c0:c0 + w].sum())
        if count > best_count:
            best, best_count = (c0, r0, c0 + w, r0 + h), count
    return best


def _place_fake(painted_px: shapely.Geometry, window_px: tuple[int, int], m_per_px: float,
                part_m: tuple[float, float], real: shapely.Geometry, params: PhotoSpecParams,
                rng: np.random.Generator) -> tuple[float, float] | None:
    """A centre for the fake's window where its painted cracks stay inside the part and clear
    of the real cracks, or None."""
    w_m, h_m = window_px[0] * m_per_px, window_px[1] * m_per_px
    sx, sy = part_m
    # The painted pixels around the window's centre (S axes: y up), in metres.
    centred = shapely.affinity.affine_transform(
        painted_px, [m_per_px, 0.0, 0.0, -m_per_px, -w_m / 2, h_m / 2])
    inner = shapely.box(-sx / 2, -sy / 2, sx / 2, sy / 2).buffer(-EDGE_MARGIN_M)
    # Placed with room to spare: the spec rounds ``at`` and ``size``, and is checked again.
    keep_out = real.buffer(PHOTO_FAKE_CLEARANCE_M * PLACEMENT_SLACK)
    for _ in range(params.placements_tried):
        at = (rng.uniform(-sx / 2 + w_m / 2, sx / 2 - w_m / 2) if sx > w_m else 0.0,
              rng.uniform(-sy / 2 + h_m / 2, sy / 2 - h_m / 2) if sy > h_m else 0.0)
        moved = shapely.affinity.translate(centred, *at)
        if inner.contains(moved) and not moved.intersects(keep_out):
            return round(at[0], 5), round(at[1], 5)
    return None


def write_photo_specs(pairs: list[tuple[str, Path, Path]], out_dir: Path, n: int | None,
                      seed: int, params: PhotoSpecParams = PhotoSpecParams()
                      ) -> Iterator[WrittenSpec]:
    """One spec per photo of ``pairs`` (stem, image, mask; in sorted order, the first ``n``)
    written to ``out_dir/NAME.yaml``, yielded as it is written; every spec is loaded back, so
    what is written is valid. A photo whose label is unusable (e.g. empty) raises with the
    field named."""
    out_dir.mkdir(parents=True, exist_ok=True)
    chosen = pairs if n is None else pairs[:n]
    names = {}
    for stem, _, _ in chosen:
        other = names.setdefault(spec_name(stem), stem)
        if other != stem:
            raise PhotoError(f"--images: photos {other!r} and {stem!r} both make the spec name "
                             f"{spec_name(stem)!r}")
    for i, (stem, image_path, mask_path) in enumerate(chosen):
        rng = np.random.default_rng([seed, i])
        try:
            rows, cols = read_image(image_path, "--images").shape[:2]
        except PhotoError as e:
            raise PhotoError(f"{stem}: {e}") from None
        m_per_px = params.long_side_m / max(rows, cols)
        size = [round(cols * m_per_px, 6), round(rows * m_per_px, 6), params.thickness_m]
        data = {"name": spec_name(stem), "size": size,
                "photo": {"image": os.path.relpath(image_path, out_dir),
                          "mask": os.path.relpath(mask_path, out_dir),
                          "depth": params.depth_m},
                "texture_seed": i}
        base = _load(out_dir, data, stem)
        fake_from, message = None, "no fake"
        if (i + 1) % params.fake_every == 0 and len(pairs) > 1:
            others = [p for p in pairs if p[0] != stem]
            other_stem, other_image, other_mask = others[int(rng.integers(len(others)))]
            added, message = _add_fake(data, base, other_image, other_mask, m_per_px, size,
                                       out_dir, params, rng)
            fake_from = other_stem if added else None
        path = out_dir / f"{data['name']}.yaml"
        header = (f"# drake-crack make-photo-structures: photo {stem}"
                  + (f", painted fake from photo {fake_from}" if fake_from else "") + "\n")
        path.write_text(header + yaml.safe_dump(data, sort_keys=False,
                                                default_flow_style=None))
        yield WrittenSpec(path=path, spec=load_spec(path), fake_from=fake_from, message=message)


def _load(out_dir: Path, data: dict, stem: str) -> StructureSpec:
    """The spec ``data`` would be, read as if it were written in ``out_dir`` (paths relative to
    it); its errors name the photo."""
    try:
        return parse_spec(data, base_dir=out_dir)
    except StructureSpecError as e:
        raise StructureSpecError(f"photo {stem}: {e}") from None


def _add_fake(data: dict, base: StructureSpec, image_path: Path, mask_path: Path,
              m_per_px: float, size: list[float], out_dir: Path, params: PhotoSpecParams,
              rng: np.random.Generator) -> tuple[bool, str]:
    """Adds a painted fake from the photo at ``image_path`` to ``data``: whether it did, and
    what it did in one line."""
    image = read_image(image_path, "fake photo")
    mask = read_mask(mask_path, "fake mask", image.shape[:2], "fake photo")
    window = _fake_window(mask, params, rng)
    if window is None:
        return False, (f"no fake: none of the {params.fake_windows_tried} windows of photo "
                       f"{image_path.stem} tried holds crack pixels")
    c0, r0, c1, r1 = window
    cleaned, _ = drop_specks(join_corners(mask[r0:r1, c0:c1]), PHOTO_MIN_AREA_M2 / m_per_px**2)
    painted = shapely.union_all(pixel_polygons(cleaned))
    if painted.is_empty:
        return False, f"no fake: the window of photo {image_path.stem} holds only specks"
    real = shapely.union_all(base.crack_outlines())
    at = _place_fake(painted, (c1 - c0, r1 - r0), m_per_px, (size[0], size[1]), real, params,
                     rng)
    if at is None:
        return False, (f"no fake: no place on the part keeps photo {image_path.stem}'s cracks "
                       f"{PHOTO_FAKE_CLEARANCE_M * 1e3:g} mm clear of the real ones")
    data["photo_fakes"] = [{"image": os.path.relpath(image_path, out_dir),
                            "mask": os.path.relpath(mask_path, out_dir),
                            "crop": [c0, r0, c1, r1], "at": list(at),
                            "size": [round((c1 - c0) * m_per_px, 6),
                                     round((r1 - r0) * m_per_px, 6)]}]
    return True, f"fake from photo {image_path.stem}, window {[c0, r0, c1, r1]} at {list(at)} m"
