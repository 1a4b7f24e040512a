"""Cracked-structure specifications: the YAML format, its validation, and random specs.

A structure is a flat part (3-D printed in the paper) with real cracks cut into it and painted fake
cracks on it. Units are metres; the structure frame S has its origin at the centre of the top face,
x along the first size entry, z up (out of the top face).

```yaml
name: s01
size: [0.15, 0.10, 0.012]          # x, y, thickness
color: [0.78, 0.76, 0.72]          # base RGB 0..1
cracks:                            # real cracks: gaps cut into the part
  - points: [[-0.05, 0.0], [-0.02, 0.004], [0.01, -0.002]]   # centreline
    width: 0.0015                  # surface width; or one width per point
    depth: 0.012                   # cut depth, or one per point; >= thickness means through
fakes:                             # painted marks: colour only, no geometry
  - points: [[0.02, 0.03], [0.06, 0.028]]
    width: 0.002
    color: [0.1, 0.1, 0.1]
stains:                            # optional soft blotches in the print texture
  - center: [0.03, -0.02]
    radius: 0.012
    color: [0.6, 0.58, 0.55]
    opacity: 0.5
texture_seed: 0                    # optional: seeds the print texture
```

A spec may instead (or as well) take its top face from a labelled crack photo, its real cracks
from the photo's label mask, and painted look-alikes from other photos' cracks:

```yaml
name: p001
size: [0.144, 0.096, 0.012]        # x, y to the photo's aspect; color defaults to the photo's
photo: {image: 001.jpg, mask: 001.png, depth: 0.006}     # min_area (m²), scale (m/px) optional
photo_fakes: [{image: 002.jpg, mask: 002.png, at: [0.02, 0.01], size: [0.05, 0.033]}]
                                   # crop: [col0, row0, col1, row1] optional, a window of it
```

Photo and mask paths are relative to the spec's folder. The photo is stretched over the whole top
face; the mask's crack regions are cut to ``depth`` (less than the thickness: a crack that runs
off the photo runs off the part, and a through cut would split it), regions smaller than
``min_area`` dropped and listed in ``notes``. A photo fake pastes the crack pixels of its photo,
stretched to ``size`` and centred at ``at``, onto the face: colour only.

Where cracks touch or cross, each may have its own depth: the deeper floor wins (see the mesh
builder).

Every validation error names the field, e.g. ``cracks[1].width[2]: must be > 0, got -0.001``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from drake_crack.errors import InputError, read_text_file
from drake_crack.paths import STRUCTURES_DIR
from drake_crack.structures.photo import (PhotoError, PhotoLayer, drop_specks, join_corners,
                                          read_image, read_mask)

# A crack's outline must keep this far from the part's edge so every crack is a closed gap.
EDGE_MARGIN_M = 0.002
# The largest part (m): it must fit the table and the camera's view, and its texture (0.1 mm a
# pixel) stays at most 5000 px a side.
MAX_SIZE_M = (0.5, 0.5, 0.1)
# The largest stain (m); its blur kernel grows with it.
MAX_STAIN_RADIUS_M = 0.05
# Circle resolution (segments per quarter turn) of the rounded joints and ends of outlines.
OUTLINE_QUAD_SEGS = 4
# A photo's crack regions smaller than this (m²) are label specks, dropped by default.
PHOTO_MIN_AREA_M2 = 1e-6
# A photo's pixels may be stretched this much more along one axis than the other (relative).
PHOTO_ASPECT_TOLERANCE = 0.02
# A painted photo fake keeps this clear of the real cracks (m), so labels never overlap.
PHOTO_FAKE_CLEARANCE_M = 0.001
# Where a point lies on a crack's outline within this (m) it takes that crack's depth: the mesh's
# gap outline is the cracks' union grown by a few micrometres.
DEPTH_QUERY_TOLERANCE_M = 1e-5
# The default structures are the specs shipped in models/structures (s01 … s10).
DEFAULT_NAMES = tuple(sorted(p.stem for p in STRUCTURES_DIR.glob("*.yaml")))


class StructureSpecError(InputError):
    """A structure spec that cannot be built; the message names the offending field."""


@dataclass(frozen=True)
class Mark:
    """A polyline of varying width in the structure's top face: a crack or a painted fake."""

    points_m: np.ndarray          # (N, 2) centreline in S, metres
    widths_m: np.ndarray          # (N,) surface width at each point, metres

    def outline(self) -> Polygon:
        """The surface outline: the union of tapered segments with round joints and ends."""
        pieces = []
        for i, (p, w) in enumerate(zip(self.points_m, self.widths_m)):
            pieces.append(Point(p).buffer(w / 2, quad_segs=OUTLINE_QUAD_SEGS))
            if i + 1 < len(self.points_m):
                q, wq = self.points_m[i + 1], self.widths_m[i + 1]
                t = (q - p) / np.linalg.norm(q - p)
                n = np.array([-t[1], t[0]])
                pieces.append(Polygon([p + n * w / 2, q + n * wq / 2, q - n * wq / 2,
                                       p - n * w / 2]))
        return unary_union(pieces)

    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.points_m, axis=0), axis=1).sum())


@dataclass(frozen=True)
class Crack(Mark):
    depths_m: np.ndarray          # (N,) cut depth at each centreline point, metres

    @property
    def depth_m(self) -> float:
        """The deepest cut along the crack."""
        return float(np.max(self.depths_m))

    def depth_at(self, points_m: np.ndarray) -> np.ndarray:
        """Cut depth (m) at points (N, 2): the depth of the nearest centreline point, linear
        between the spec's points."""
        line = LineString(self.points_m)
        along = shapely.line_locate_point(line, shapely.points(np.asarray(points_m, float)))
        stations = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points_m,
                                                                          axis=0), axis=1))])
        return np.interp(along, stations, self.depths_m)


@dataclass(frozen=True)
class Fake(Mark):
    color: tuple[float, float, float] = (0.1, 0.1, 0.1)


@dataclass(frozen=True)
class Stain:
    center_m: np.ndarray
    radius_m: float
    color: tuple[float, float, float]
    opacity: float


@dataclass(frozen=True, eq=False)
class PhotoCracks:
    """The real cracks of a photo structure: its label mask's regions, cut to one depth."""

    layer: PhotoLayer
    depth_m: float


@dataclass(frozen=True)
class StructureSpec:
    name: str
    size_m: tuple[float, float, float]
    color: tuple[float, float, float]
    cracks: tuple[Crack, ...] = ()
    fakes: tuple[Fake, ...] = ()
    stains: tuple[Stain, ...] = ()
    texture_seed: int = 0
    photo: PhotoCracks | None = None
    photo_fakes: tuple[PhotoLayer, ...] = ()
    source: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def thickness_m(self) -> float:
        return self.size_m[2]

    @property
    def has_fakes(self) -> bool:
        return bool(self.fakes or self.photo_fakes)

    def notes(self) -> list[str]:
        """What the build leaves out of the spec's inputs (e.g. label specks), one line each."""
        notes = self.photo.layer.notes("photo") if self.photo is not None else []
        for i, layer in enumerate(self.photo_fakes):
            notes += layer.notes(f"photo_fakes[{i}]")
        return notes

    def crack_outlines(self) -> list[Polygon]:
        """The real cracks' surface outlines: the polyline cracks', then the photo's regions."""
        outlines = [c.outline() for c in self.cracks]
        if self.photo is not None:
            part = self.part_outline()
            outlines += [r.intersection(part) for r in self.photo.layer.regions]
        return outlines

    def depth_at(self, points_m: np.ndarray) -> np.ndarray:
        """Cut depth (m, not clamped to the thickness) at top-face points (N, 2): the deepest of
        the cracks whose outline holds the point (within ``DEPTH_QUERY_TOLERANCE_M``), 0 off
        every crack."""
        points = shapely.points(np.asarray(points_m, float).reshape(-1, 2))
        depth = np.zeros(len(points))
        for crack in self.cracks:
            outline = crack.outline()
            shapely.prepare(outline)
            near = shapely.dwithin(outline, points, DEPTH_QUERY_TOLERANCE_M)
            if near.any():
                depth[near] = np.maximum(depth[near], crack.depth_at(
                    shapely.get_coordinates(points[near])))
        if self.photo is not None:
            regions = shapely.union_all(list(self.photo.layer.regions))
            shapely.prepare(regions)
            near = shapely.dwithin(regions, points, DEPTH_QUERY_TOLERANCE_M)
            depth[near] = np.maximum(depth[near], self.photo.depth_m)
        return depth

    def part_outline(self) -> Polygon:
        sx, sy = self.size_m[0] / 2, self.size_m[1] / 2
        return Polygon([(-sx, -sy), (sx, -sy), (sx, sy), (-sx, sy)])

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.source, sort_keys=False, default_flow_style=None)


# --- parsing and validation -------------------------------------------------------------------

def _fail(field_name: str, message: str) -> None:
    raise StructureSpecError(f"{field_name}: {message}")


def _check_keys(data: Any, where: str, required: set[str], optional: set[str]) -> None:
    if not isinstance(data, dict):
        _fail(where or "spec", f"must be a mapping, got {type(data).__name__}")
    prefix = f"{where}." if where else ""
    for key in data:
        if key not in required | optional:
            _fail(f"{prefix}{key}", f"unknown key (expected one of {sorted(required | optional)})")
    for key in sorted(required):
        if key not in data:
            _fail(f"{prefix}{key}", "missing")


def _number(value: Any, where: str, low: float | None = None, high: float | None = None,
            strict_low: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        _fail(where, f"must be a finite number, got {value!r}")
    value = float(value)
    if low is not None and (value <= low if strict_low else value < low):
        _fail(where, f"must be {'>' if strict_low else '>='} {low:g}, got {value:g}")
    if high is not None and value > high:
        _fail(where, f"must be <= {high:g}, got {value:g}")
    return value


def _vector(value: Any, where: str, n: int, **bounds) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        _fail(where, f"must be a list of {n} numbers, got {value!r}")
    return tuple(_number(v, f"{where}[{i}]", **bounds) for i, v in enumerate(value))


def _color(value: Any, where: str) -> tuple[float, float, float]:
    return _vector(value, where, 3, low=0.0, high=1.0)


def _polyline(value: Any, where: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) < 2:
        _fail(where, f"must be a list of at least 2 [x, y] points, got {value!r}")
    points = np.array([_vector(p, f"{where}[{i}]", 2) for i, p in enumerate(value)])
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if np.any(steps < 1e-6):
        _fail(where, f"point {int(np.argmin(steps)) + 1} repeats the point before it")
    if not LineString(points).is_simple:
        _fail(where, "centreline intersects itself (self-intersecting outline)")
    return points


def _per_point(value: Any, where: str, n_points: int, what: str) -> np.ndarray:
    if isinstance(value, (list, tuple)):
        if len(value) != n_points:
            _fail(where, f"has {len(value)} {what} for {n_points} points")
        return np.array([_number(w, f"{where}[{i}]", low=0.0, strict_low=True)
                         for i, w in enumerate(value)])
    return np.full(n_points, _number(value, where, low=0.0, strict_low=True))


def _inside_part(outline: Polygon, part: Polygon, where: str) -> None:
    if not part.buffer(-EDGE_MARGIN_M).contains(outline):
        _fail(where, f"the mark's outline leaves the part (it must keep {EDGE_MARGIN_M * 1e3:g} mm "
                     "inside the edge)")


def _mark_geometry(data: Any, where: str, own_key: str, part: Polygon
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Centreline and widths of a crack or fake (whose own extra key is ``own_key``), checked to
    lie inside the part."""
    _check_keys(data, where, {"points", "width", own_key}, set())
    points = _polyline(data["points"], f"{where}.points")
    mark = Mark(points_m=points, widths_m=_per_point(data["width"], f"{where}.width",
                                                     len(points), "widths"))
    _inside_part(mark.outline(), part, f"{where}.points")
    return mark.points_m, mark.widths_m


def _path(value: Any, where: str, base_dir: Path) -> Path:
    if not isinstance(value, str) or not value or "\0" in value:
        _fail(where, f"must be a file path, got {value!r}")
    return (base_dir / value).resolve()


def _crop(value: Any, where: str, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """A pixel window ``[col0, row0, col1, row1]`` (end exclusive) inside an image of ``shape``."""
    if (not isinstance(value, (list, tuple)) or len(value) != 4
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        _fail(where, f"must be 4 whole pixels [col0, row0, col1, row1], got {value!r}")
    c0, r0, c1, r1 = value
    if not (0 <= c0 < c1 <= shape[1] and 0 <= r0 < r1 <= shape[0]):
        _fail(where, f"{list(value)} is not a window of the {shape[1]}×{shape[0]} px photo")
    return c0, r0, c1, r1


def _photo_layer(data: dict, where: str, base_dir: Path, center_m, size_m, size_where: str,
                 min_area_m2: float) -> PhotoLayer:
    """A photo and its mask (or a ``crop`` window of both), read, checked against the rectangle
    they are stretched over, and cleaned (see ``structures.photo``)."""
    image_path = _path(data["image"], f"{where}.image", base_dir)
    mask_path = _path(data["mask"], f"{where}.mask", base_dir)
    try:
        image = read_image(image_path, f"{where}.image")
        mask = read_mask(mask_path, f"{where}.mask", image.shape[:2], f"{where}.image")
    except PhotoError as e:
        raise StructureSpecError(str(e)) from None
    if "crop" in data:
        c0, r0, c1, r1 = _crop(data["crop"], f"{where}.crop", mask.shape)
        image, mask = image[r0:r1, c0:c1], mask[r0:r1, c0:c1]
    rows, cols = mask.shape
    photo_aspect, size_aspect = cols / rows, size_m[0] / size_m[1]
    if abs(size_aspect / photo_aspect - 1.0) > PHOTO_ASPECT_TOLERANCE:
        _fail(size_where, f"{size_m[0]:g} × {size_m[1]:g} m has the aspect {size_aspect:.3f}, but "
                          f"{where}.image is {cols}×{rows} px ({photo_aspect:.3f}); the photo "
                          "would be stretched")
    if mask.all():
        _fail(f"{where}.mask", f"{mask_path} is crack everywhere (crack = above half of full "
                               "scale; is it inverted?)")
    if not mask.any():
        window = f" in {where}.crop" if "crop" in data else ""
        _fail(f"{where}.mask", f"{mask_path} has no crack pixels{window} (crack = above half of "
                               "full scale, e.g. 255)")
    pixel_area_m2 = size_m[0] / cols * size_m[1] / rows
    cleaned, dropped = drop_specks(join_corners(mask), min_area_m2 / pixel_area_m2)
    if not cleaned.any():
        _fail(f"{where}.mask", f"every crack region of {mask_path} is smaller than "
                               f"{min_area_m2 * 1e6:g} mm² ({where}.min_area)")
    return PhotoLayer(image_path=image_path, mask_path=mask_path,
                      center_m=tuple(float(v) for v in center_m),
                      size_m=tuple(float(v) for v in size_m), image=image, mask=cleaned,
                      min_area_m2=min_area_m2, dropped_px=dropped)


def _photo(data: Any, size: tuple[float, float, float], base_dir: Path) -> PhotoCracks:
    _check_keys(data, "photo", {"image", "mask", "depth"}, {"min_area", "scale"})
    depth = _number(data["depth"], "photo.depth", low=0.0, strict_low=True)
    if depth >= size[2]:
        _fail("photo.depth", f"must be less than the thickness size[2] = {size[2]:g} m, got "
                             f"{depth:g} (a photo's crack may run off the part; cut through, it "
                             "would split it)")
    min_area = _number(data.get("min_area", PHOTO_MIN_AREA_M2), "photo.min_area", low=0.0)
    layer = _photo_layer(data, "photo", base_dir, (0.0, 0.0), size[:2], "size", min_area)
    if "scale" in data:
        scale = _number(data["scale"], "photo.scale", low=0.0, strict_low=True)
        expected = (layer.shape_px[1] * scale, layer.shape_px[0] * scale)
        if not np.allclose(size[:2], expected, rtol=PHOTO_ASPECT_TOLERANCE):
            _fail("size", f"[{size[0]:g}, {size[1]:g}] disagrees with photo.scale {scale:g} m/px "
                          f"× {layer.shape_px[1]}×{layer.shape_px[0]} px = "
                          f"[{expected[0]:g}, {expected[1]:g}]")
    return PhotoCracks(layer=layer, depth_m=depth)


def _photo_fake(data: Any, where: str, part: Polygon, real: Polygon, base_dir: Path
                ) -> PhotoLayer:
    _check_keys(data, where, {"image", "mask", "at", "size"}, {"min_area", "crop"})
    at = _vector(data["at"], f"{where}.at", 2)
    size = _vector(data["size"], f"{where}.size", 2, low=0.0, strict_low=True)
    min_area = _number(data.get("min_area", PHOTO_MIN_AREA_M2), f"{where}.min_area", low=0.0)
    layer = _photo_layer(data, where, base_dir, at, size, f"{where}.size", min_area)
    painted = shapely.union_all(list(layer.regions))
    if not part.buffer(-EDGE_MARGIN_M).contains(painted):
        _fail(f"{where}.at", f"the painted cracks leave the part (they must keep "
                             f"{EDGE_MARGIN_M * 1e3:g} mm inside the edge)")
    if painted.intersects(real.buffer(PHOTO_FAKE_CLEARANCE_M)):
        _fail(f"{where}.at", f"the painted cracks come within {PHOTO_FAKE_CLEARANCE_M * 1e3:g} mm "
                             "of a real crack")
    return layer


def parse_spec(data: Any, base_dir: str | Path | None = None) -> StructureSpec:
    """Validate a spec mapping (as loaded from YAML) and build the typed spec. Photo paths are
    relative to ``base_dir`` (the spec file's folder; the working folder when None)."""
    _check_keys(data, "", {"name", "size"}, {"color", "cracks", "fakes", "stains", "texture_seed",
                                             "photo", "photo_fakes"})
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    name = data["name"]
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_\-]+", name):
        _fail("name", f"must be letters, digits, '_' or '-', got {name!r}")
    size = _vector(data["size"], "size", 3, low=0.0, strict_low=True)
    for i, (value, most) in enumerate(zip(size, MAX_SIZE_M)):
        if value > most:
            _fail(f"size[{i}]", f"must be <= {most:g} m, got {value:g}")
    photo = _photo(data["photo"], size, base_dir) if "photo" in data else None
    if "color" in data:
        color = _color(data["color"], "color")
    elif photo is not None:
        color = photo.layer.background_color()
    else:
        _fail("color", "missing (only a photo structure takes its colour from its photo)")
    seed = data.get("texture_seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        _fail("texture_seed", f"must be a non-negative integer, got {seed!r}")
    part = StructureSpec(name=name, size_m=size, color=color).part_outline()

    cracks = []
    for i, c in enumerate(data.get("cracks") or []):
        where = f"cracks[{i}]"
        points, widths = _mark_geometry(c, where, "depth", part)
        depths = _per_point(c["depth"], f"{where}.depth", len(points), "depths")
        cracks.append(Crack(points, widths, depths_m=depths))

    fakes = []
    for i, f in enumerate(data.get("fakes") or []):
        where = f"fakes[{i}]"
        fakes.append(Fake(*_mark_geometry(f, where, "color", part),
                          color=_color(f["color"], f"{where}.color")))

    photo_fakes = []
    photo_fake_data = data.get("photo_fakes") or []
    if not isinstance(photo_fake_data, list):
        _fail("photo_fakes", f"must be a list, got {type(photo_fake_data).__name__}")
    if photo_fake_data:
        real = shapely.union_all(StructureSpec(name=name, size_m=size, color=color,
                                               cracks=tuple(cracks), photo=photo)
                                 .crack_outlines())
        for i, f in enumerate(photo_fake_data):
            photo_fakes.append(_photo_fake(f, f"photo_fakes[{i}]", part, real, base_dir))

    stains = []
    for i, s in enumerate(data.get("stains") or []):
        where = f"stains[{i}]"
        _check_keys(s, where, {"center", "radius", "color"}, {"opacity"})
        stains.append(Stain(center_m=np.array(_vector(s["center"], f"{where}.center", 2)),
                            radius_m=_number(s["radius"], f"{where}.radius", low=0.0,
                                             high=MAX_STAIN_RADIUS_M, strict_low=True),
                            color=_color(s["color"], f"{where}.color"),
                            opacity=_number(s.get("opacity", 0.5), f"{where}.opacity", low=0.0,
                                            high=1.0)))
    source = _resolved_source(data, photo, photo_fakes)
    return StructureSpec(name=name, size_m=size, color=color, cracks=tuple(cracks),
                         fakes=tuple(fakes), stains=tuple(stains), texture_seed=seed,
                         photo=photo, photo_fakes=tuple(photo_fakes), source=source)


def _resolved_source(data: dict, photo: PhotoCracks | None, photo_fakes: list[PhotoLayer]
                     ) -> dict:
    """The spec as given, with photo paths made absolute so that a copy written anywhere (the
    build folder, a cache) loads the same photos."""
    if photo is None and not photo_fakes:
        return data
    source = dict(data)
    if photo is not None:
        source["photo"] = {**data["photo"], "image": str(photo.layer.image_path),
                           "mask": str(photo.layer.mask_path)}
    if photo_fakes:
        source["photo_fakes"] = [{**f, "image": str(layer.image_path),
                                  "mask": str(layer.mask_path)}
                                 for f, layer in zip(data["photo_fakes"], photo_fakes)]
    return source


def load_spec(path: str | Path) -> StructureSpec:
    path = Path(path)
    try:
        data = yaml.safe_load(read_text_file(path, "structure spec"))
    except InputError as e:
        raise StructureSpecError(str(e)) from None
    except yaml.YAMLError as e:
        raise StructureSpecError(f"{path}: not valid YAML: {e}") from None
    try:
        return parse_spec(data, base_dir=path.resolve().parent)
    except StructureSpecError as e:
        raise StructureSpecError(f"{path}: {e}") from None


def spec_files(folder: str | Path, field: str) -> list[Path]:
    """The ``*.yaml`` / ``*.yml`` specs in ``folder``, sorted; a folder without one is refused
    naming ``field`` (the option it came from)."""
    folder = Path(folder)
    specs = sorted(p for p in folder.iterdir() if p.suffix in (".yaml", ".yml"))
    if not specs:
        raise InputError(f"{field}: the folder {folder} holds no *.yaml spec")
    return specs


def resolve_spec(name_or_path: str | Path) -> StructureSpec:
    """A default structure's name (``s01`` … ``s10``) or a path to a spec YAML file."""
    text = str(name_or_path)
    if text in DEFAULT_NAMES:
        return load_spec(STRUCTURES_DIR / f"{text}.yaml")
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return load_spec(path)
    raise StructureSpecError(
        f"structure: {text!r} is neither a default structure ({', '.join(DEFAULT_NAMES)}) "
        "nor a spec file")


# --- random specs ----------------------------------------------------------------------------

WIDTH_DISTRIBUTIONS = ("log-uniform", "uniform")
# Widths are written to the micrometre: a tenth of the narrowest hairline the generator draws.
WIDTH_DIGITS = 6


@dataclass(frozen=True)
class RandomSpecRanges:
    """Ranges the random structure generator draws from (metres).

    Crack widths (``width_m``) span what an inspector meets, from 0.1 mm hairlines to 10 mm open
    cracks, drawn log-uniform by default: each decade as likely as the next, so the hairlines
    that vision struggles with are not drowned by the wide cracks. A crack's width varies along
    it (``width_taper``, a factor per point) and a branch has its own width, a share
    (``branch_width_ratio``) of its parent's. Wider cracks run deeper: the depth is at least
    ``depth_per_width`` times the crack's widest point (capped by the part's thickness, where it
    is cut through). Painted fakes keep the width of a marker line (``fake_width_m``).

    A crack has a branch with ``branch_probability``; a branch leaves its crack at
    ``branch_angle_rad``, or, for ``shallow_branch_share`` of them, at ``shallow_branch_angle_rad``
    and runs alongside it: two arms a millimetre or two apart with a ridge of part between them,
    as the fork of the default structure s09. Cracks keep ``clearance_m`` apart, so only such a
    fork shows a tactile view a ridge that narrow."""

    size_x_m: tuple[float, float] = (0.12, 0.18)
    size_y_m: tuple[float, float] = (0.08, 0.12)
    thickness_m: tuple[float, float] = (0.008, 0.015)
    width_m: tuple[float, float] = (0.0001, 0.010)
    width_distribution: str = "log-uniform"
    width_taper: tuple[float, float] = (0.5, 1.3)
    branch_width_ratio: tuple[float, float] = (0.3, 1.0)
    depth_per_width: float = 2.0
    fake_width_m: tuple[float, float] = (0.0005, 0.003)
    branch_probability: float = 0.35
    branch_angle_rad: tuple[float, float] = (0.5, 1.2)
    shallow_branch_share: float = 0.0
    shallow_branch_angle_rad: tuple[float, float] = (0.08, 0.25)
    n_cracks: tuple[int, int] = (1, 3)
    n_fakes: tuple[int, int] = (0, 3)
    n_stains: tuple[int, int] = (0, 3)
    crack_length_m: tuple[float, float] = (0.04, 0.11)
    crack_jitter_m: float = 0.0006
    fake_length_m: tuple[float, float] = (0.02, 0.07)
    # Marks keep this clear of each other (outline to outline) so their ground truth does not
    # overlap.
    clearance_m: float = 0.004

    def __post_init__(self):
        for name in ("width_m", "fake_width_m", "width_taper", "branch_width_ratio",
                     "branch_angle_rad", "shallow_branch_angle_rad"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
                raise StructureSpecError(f"{name}: must be two numbers 0 < low <= high, got "
                                         f"({lo:g}, {hi:g})")
        if self.width_distribution not in WIDTH_DISTRIBUTIONS:
            raise StructureSpecError(f"width_distribution: must be one of "
                                     f"{', '.join(WIDTH_DISTRIBUTIONS)}, got "
                                     f"{self.width_distribution!r}")
        for name in ("branch_probability", "shallow_branch_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise StructureSpecError(f"{name}: must be within 0-1, got "
                                         f"{getattr(self, name):g}")
        if not (math.isfinite(self.depth_per_width) and self.depth_per_width >= 0.0):
            raise StructureSpecError(f"depth_per_width: must be >= 0, got "
                                     f"{self.depth_per_width:g}")

    def draw_width_m(self, rng: np.random.Generator) -> float:
        lo, hi = self.width_m
        if self.width_distribution == "uniform":
            return float(rng.uniform(lo, hi))
        return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _random_path(rng: np.random.Generator, start: np.ndarray, heading: float, length: float,
                 curvature: float, jitter_m: float) -> np.ndarray:
    """A polyline of the given length: a smooth random walk (no turns when ``curvature`` is 0),
    resampled every few millimetres with sideways jitter, the zig-zag of a fracture."""
    n = int(rng.integers(3, 8)) if curvature > 0 else 2
    step = length / (n - 1)
    coarse = [start]
    for _ in range(n - 1):
        heading += rng.normal(0.0, curvature)
        coarse.append(coarse[-1] + step * np.array([np.cos(heading), np.sin(heading)]))
    if jitter_m <= 0:
        return np.array(coarse)
    line = LineString(coarse)
    n_fine = max(2, int(line.length / rng.uniform(0.003, 0.006)) + 1)
    s = np.linspace(0.0, line.length, n_fine)
    fine = np.array([line.interpolate(d).coords[0] for d in s])
    tangent = np.gradient(fine, axis=0)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    offsets = rng.normal(0.0, jitter_m, n_fine)
    offsets[[0, -1]] = 0.0
    return fine + normal * offsets[:, None]


def _random_widths(rng: np.random.Generator, n: int, w: float, bounds_m: tuple[float, float],
                   taper: tuple[float, float]) -> float | list[float]:
    """Width ``w`` for the whole mark, or a width per point about it (a crack that narrows and
    widens), within ``bounds_m``."""
    if rng.random() < 0.5:
        return round(float(w), WIDTH_DIGITS)
    return round_list(np.clip(w * rng.uniform(*taper, n), *bounds_m), WIDTH_DIGITS)


def round_list(values, digits: int = 5) -> list:
    return [round(float(v), digits) for v in np.ravel(values)]


def random_spec(seed: int, name: str | None = None, with_fakes: bool | None = None,
                ranges: RandomSpecRanges = RandomSpecRanges(), max_tries: int = 200
                ) -> StructureSpec:
    """Draw a valid spec: straight, curved and branched cracks, widths within ``ranges.width_m``
    (fakes' within ``ranges.fake_width_m``), painted fakes (none when ``with_fakes`` is False;
    at least one when True)."""
    rng = np.random.default_rng(seed)
    sx = round(rng.uniform(*ranges.size_x_m), 4)
    sy = round(rng.uniform(*ranges.size_y_m), 4)
    t = round(rng.uniform(*ranges.thickness_m), 4)
    data: dict[str, Any] = {
        "name": name or f"r{seed:05d}",
        "size": [sx, sy, t],
        "color": round_list(np.clip(rng.uniform(0.55, 0.85) * np.array([1.0, 0.98, 0.94])
                                    + rng.normal(0.0, 0.01, 3), 0.3, 0.95), 3),
        "cracks": [], "fakes": [], "stains": [], "texture_seed": int(seed),
    }
    part = Polygon([(-sx / 2, -sy / 2), (sx / 2, -sy / 2), (sx / 2, sy / 2), (-sx / 2, sy / 2)])
    occupied = []

    def place(length_range, jitter_m: float, with_branch: bool, width_m: float,
              width_bounds_m: tuple[float, float]) -> list[dict] | None:
        for _ in range(max_tries):
            start = np.array([rng.uniform(-sx / 2, sx / 2), rng.uniform(-sy / 2, sy / 2)])
            heading = rng.uniform(-np.pi, np.pi)
            curvature = 0.0 if rng.random() < 0.3 else rng.uniform(0.1, 0.5)
            main = _random_path(rng, start, heading, rng.uniform(*length_range), curvature,
                                jitter_m)
            paths, widths = [main], [width_m]
            if with_branch and len(main) >= 3:
                k = int(rng.integers(1, len(main) - 1))
                seg = main[k + 1] - main[k - 1]
                side = rng.choice([-1.0, 1.0])
                # The share's draw only when there is a share: the defaults' structures stay
                # those drawn before it existed.
                share = ranges.shallow_branch_share
                shallow = share > 0 and rng.random() < share
                angle = rng.uniform(*(ranges.shallow_branch_angle_rad if shallow
                                      else ranges.branch_angle_rad))
                branch_heading = np.arctan2(seg[1], seg[0]) + side * angle
                branch = _random_path(rng, main[k], branch_heading,
                                      rng.uniform(0.3, 0.6) * LineString(main).length, 0.2,
                                      jitter_m)
                paths.append(branch)
                widths.append(max(width_bounds_m[0],
                                  width_m * rng.uniform(*ranges.branch_width_ratio)))
            marks = [{"points": [round_list(p, 5) for p in path],
                      "width": _random_widths(rng, len(path), w, width_bounds_m,
                                              ranges.width_taper)}
                     for path, w in zip(paths, widths)]
            half_width = max(float(np.max(m["width"])) for m in marks) / 2
            lines = [LineString(p) for p in paths]
            inner = part.buffer(-EDGE_MARGIN_M - half_width)
            if not all(inner.contains(line) and line.is_simple for line in lines):
                continue
            if len(lines) == 2 and lines[0].intersection(lines[1]).length > 0:
                continue
            region = unary_union(lines).buffer(ranges.clearance_m / 2 + half_width)
            if any(region.intersects(o) for o in occupied):
                continue
            occupied.append(region)
            return marks
        return None

    for _ in range(int(rng.integers(ranges.n_cracks[0], ranges.n_cracks[1] + 1))):
        marks = place(ranges.crack_length_m, ranges.crack_jitter_m,
                      with_branch=rng.random() < ranges.branch_probability,
                      width_m=ranges.draw_width_m(rng),
                      width_bounds_m=ranges.width_m)
        if marks is None:
            continue
        depth = t if rng.random() < 0.5 else rng.uniform(0.4, 0.9) * t
        widest = max(float(np.max(m["width"])) for m in marks)
        depth = round(min(t, max(depth, ranges.depth_per_width * widest)), 5)
        for mark in marks:
            mark["depth"] = depth
            data["cracks"].append(mark)
    lo, hi = ranges.n_fakes
    if with_fakes is True:
        lo = max(lo, 1)
    n_fakes = 0 if with_fakes is False else int(rng.integers(lo, hi + 1))
    for _ in range(n_fakes):
        marks = place(ranges.fake_length_m, 0.0, with_branch=False,
                      width_m=float(rng.uniform(*ranges.fake_width_m)),
                      width_bounds_m=ranges.fake_width_m)
        if marks is None:
            continue
        marks[0]["color"] = round_list(rng.uniform(0.05, 0.25) * np.ones(3)
                                       + rng.normal(0, 0.02, 3), 3)
        data["fakes"].append(marks[0])
    for _ in range(int(rng.integers(ranges.n_stains[0], ranges.n_stains[1] + 1))):
        shade = rng.uniform(0.75, 1.1)
        data["stains"].append({
            "center": round_list([rng.uniform(-sx / 2, sx / 2), rng.uniform(-sy / 2, sy / 2)], 4),
            "radius": round(rng.uniform(0.005, 0.02), 4),
            "color": round_list(np.clip(np.array(data["color"]) * shade, 0, 1), 3),
            "opacity": round(rng.uniform(0.2, 0.6), 3)})
    if not data["cracks"]:
        raise StructureSpecError(f"seed {seed}: could not place a crack in {max_tries} tries")
    return parse_spec(data)
