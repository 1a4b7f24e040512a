"""Builds a structure spec into files Drake loads: a watertight OBJ whose crack gaps are real
geometry, its print texture, an SDF and the ground truth.

Geometry (structure frame S, metres): the part spans ``[-sx/2, sx/2] × [-sy/2, sy/2] × [-t, 0]``.
It is a height field over the top face: solid from ``z = -t`` up to 0 off the cracks, and up to
``-depth(x, y)`` in the gaps, where the depth at a point is the deepest of the cracks whose
outline holds it (a crack's depth may vary along it; where cracks touch or cross, the deeper
floor wins). The floor is triangulated between the gap outline's vertices, which are spaced at
most ``FLOOR_SEGMENT_M`` apart, so a floor that changes depth along a crack follows it to within a
segment, and where a shallow crack meets a deep one its floor falls to the deeper within about a
segment (a steep ramp for what would be a step). A connected gap region whose every outline
vertex is at least ``t`` deep is cut through (no floor); any other keeps a floor at least
``FLOOR_SKIN_M`` thick. Painted fakes, photo fakes and stains exist only in the texture.

Seen from a camera, a narrow gap is dark because its walls and floor get little light; the renderer
does no ambient occlusion, so the gap's walls and floor take a dark patch of the texture atlas
instead (``GAP_SHADE``: the base colour darkened). This is a baked approximation of the occlusion,
stated here because it decides how visible a real crack is.

Texture atlas (OBJ v = 0 at the image's bottom row): the top face fills the image above a band of
``BAND_PX`` rows (for a photo structure, the photo stretched over it); the band's left half is
the gap interior colour, its right half the part's side colour. Top-face pixel (row r, column c) is the point ``x = -sx/2 + (c + 0.5)/ppm``,
``y = sy/2 - (r + 0.5)/ppm`` with ``ppm = TEXTURE_PX_PER_M``.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.ops import polygonize, unary_union

from drake_crack.paths import cache_dir
from drake_crack.structures.photo import PhotoLayer
from drake_crack.structures.spec import Mark, StructureSpec

TEXTURE_PX_PER_M = 10000.0          # 0.1 mm per texture pixel
BAND_PX = 32
GAP_SHADE = 0.22                    # gap interior colour = base colour × this
PLA_DENSITY_KG_M3 = 1240.0
FRICTION = 0.5
# SAP adds the relaxation times of the two geometries in contact; left unset, a rigid part would
# bring the plant's 0.1 s default and make every press feel ten times stiffer than the gel is.
RELAXATION_TIME_S = 0.0
# Outline vertices closer than this are merged: it keeps triangles well shaped and is far below
# what either sensor resolves (GelSight ≈ 22 µm per pixel).
SIMPLIFY_TOLERANCE_M = 2e-6
WELD_DIGITS = 9
# The longest gap outline segment (m): the floor's depth is sampled at the outline's vertices.
FLOOR_SEGMENT_M = 0.0005
# The thinnest floor left under a gap that is not cut through (m).
FLOOR_SKIN_M = 1e-5
# Bump when the geometry or texture code changes, so cached builds are rebuilt.
BUILDER_VERSION = 5


@dataclass
class TriMesh:
    """Triangles with shared (welded) vertices and per-corner normals and texture coordinates."""

    vertices: np.ndarray            # (V, 3) metres in S
    faces: np.ndarray               # (F, 3) vertex indices, counter-clockwise seen from outside
    normals: np.ndarray             # (F, 3) outward unit normal per face
    uvs: np.ndarray                 # (F, 3, 2) texture coordinates per face corner

    def _signed_tetra_volumes(self) -> np.ndarray:
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0

    def volume_m3(self) -> float:
        return float(self._signed_tetra_volumes().sum())

    def centroid_m(self) -> np.ndarray:
        """Centre of the enclosed volume (tetrahedra from the origin to each face)."""
        volumes = self._signed_tetra_volumes()
        centres = self.vertices[self.faces].sum(axis=1) / 4.0
        return (volumes[:, None] * centres).sum(axis=0) / volumes.sum()


@dataclass(frozen=True)
class StructureFiles:
    name: str
    folder: Path
    obj: Path
    texture: Path
    sdf: Path
    ground_truth: Path

    @property
    def model_name(self) -> str:
        return f"structure_{self.name}"

    def load_ground_truth(self) -> dict:
        return json.loads(self.ground_truth.read_text())


def _polygons_of(geometry) -> list[Polygon]:
    parts = list(geometry.geoms) if hasattr(geometry, "geoms") else [geometry]
    return [p for p in parts if isinstance(p, Polygon) and not p.is_empty]


def gap_regions(spec: StructureSpec) -> list[tuple[Polygon, float, bool]]:
    """Connected gap regions of the real cracks on the top face (outline vertices at most
    ``FLOOR_SEGMENT_M`` apart), each with its deepest cut (clamped to the thickness) and whether
    it is cut through."""
    outlines = spec.crack_outlines()
    if not outlines:
        return []
    # Growing the union by a hair separates rings that touch at a single point (a crack that
    # closes a loop onto itself), which would leave a wall edge shared by four faces.
    union = unary_union(outlines).buffer(SIMPLIFY_TOLERANCE_M, quad_segs=2).simplify(
        SIMPLIFY_TOLERANCE_M).intersection(spec.part_outline())
    result = []
    for region in _polygons_of(union):
        region = shapely.segmentize(shapely.geometry.polygon.orient(region), FLOOR_SEGMENT_M)
        depths = spec.depth_at(shapely.get_coordinates(region))
        result.append((region, float(min(depths.max(), spec.thickness_m)),
                       bool(depths.min() >= spec.thickness_m)))
    return result


class _MeshBuilder:
    def __init__(self):
        self._index: dict[tuple, int] = {}
        self.vertices: list[tuple[float, float, float]] = []
        self.faces: list[tuple[int, int, int]] = []
        self.normals: list[np.ndarray] = []
        self.uvs: list[np.ndarray] = []

    def _vertex(self, p) -> int:
        key = tuple(round(float(v), WELD_DIGITS) for v in p)
        if key not in self._index:
            self._index[key] = len(self.vertices)
            self.vertices.append(key)
        return self._index[key]

    def triangle(self, a, b, c, uv) -> None:
        a, b, c = (np.asarray(p, dtype=float) for p in (a, b, c))
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-16:
            return
        self.faces.append((self._vertex(a), self._vertex(b), self._vertex(c)))
        self.normals.append(n / norm)
        self.uvs.append(np.array([uv(a), uv(b), uv(c)]))

    def surface(self, triangles: list[np.ndarray], z_of, up: bool, uv) -> None:
        """Triangles (each (3, 2) in the plane) lifted to the heights ``z_of(x, y)``, facing +z
        (up) or −z."""
        for tri in triangles:
            a, b, c = (np.array([x, y, z_of(x, y)]) for x, y in tri)
            ccw = ((tri[1][0] - tri[0][0]) * (tri[2][1] - tri[0][1])
                   - (tri[1][1] - tri[0][1]) * (tri[2][0] - tri[0][0])) > 0
            if ccw != up:
                b, c = c, b
            self.triangle(a, b, c, uv)

    def wall(self, p, q, zs_p: list[float], zs_q: list[float], uv) -> None:
        """The vertical face over the segment p→q whose material is on the left of p→q (its
        outward normal points right), spanning the heights ``zs_p`` at p and ``zs_q`` at q
        (ascending: every height at which another face meets that vertical edge, so edges
        match). Triangulated as a strip up the two sides."""
        left = [np.array([*p, z]) for z in zs_p]
        right = [np.array([*q, z]) for z in zs_q]
        i = j = 0
        while i < len(left) - 1 or j < len(right) - 1:
            if j < len(right) - 1 and (i == len(left) - 1 or zs_q[j + 1] <= zs_p[i + 1]):
                self.triangle(left[i], right[j], right[j + 1], uv)
                j += 1
            else:
                self.triangle(left[i], right[j], left[i + 1], uv)
                i += 1

    def mesh(self) -> TriMesh:
        return TriMesh(np.array(self.vertices), np.array(self.faces), np.array(self.normals),
                       np.array(self.uvs))


def _atlas_size(spec: StructureSpec) -> tuple[int, int, int]:
    """Texture width and height in pixels, and the height of the top-face part."""
    width = int(round(spec.size_m[0] * TEXTURE_PX_PER_M))
    top = int(round(spec.size_m[1] * TEXTURE_PX_PER_M))
    return width, top + BAND_PX, top


def _key(x: float, y: float) -> tuple[float, float]:
    return round(float(x), WELD_DIGITS), round(float(y), WELD_DIGITS)


def _triangulate(face: Polygon) -> list[np.ndarray]:
    return [np.asarray(tri.exterior.coords)[:3]
            for tri in shapely.constrained_delaunay_triangles(face).geoms]


def build_mesh(spec: StructureSpec) -> TriMesh:
    """The part as a watertight height field (see the module docstring)."""
    sx, sy, t = spec.size_m
    _, height, top = _atlas_size(spec)
    band_v = BAND_PX / height

    def top_uv(p):
        return (p[0] / sx + 0.5, band_v + (p[1] / sy + 0.5) * (top / height))

    def gap_uv(_):
        return (0.25, band_v / 2)

    def side_uv(_):
        return (0.75, band_v / 2)

    part = shapely.geometry.polygon.orient(spec.part_outline())
    regions = gap_regions(spec)
    gaps = unary_union([r for r, _, _ in regions]) if regions else Polygon()
    through = unary_union([r for r, _, cut in regions if cut]) if regions else Polygon()
    # Every face of the top face's arrangement shares the noded vertices of its neighbours.
    lines = unary_union([part.exterior] + [ring for r, _, _ in regions
                                           for ring in (r.exterior, *r.interiors)])
    faces = [shapely.geometry.polygon.orient(f) for f in polygonize(lines)]
    kinds = []                        # "material", "gap" or "through" per face
    for face in faces:
        inside = face.representative_point()
        kinds.append("through" if through.contains(inside) else
                     "gap" if gaps.contains(inside) else "material")
    gap_xy = np.array([c for face, kind in zip(faces, kinds) if kind == "gap"
                       for c in shapely.get_coordinates(face)]).reshape(-1, 2)
    floor_z = dict(zip((_key(x, y) for x, y in gap_xy),
                       -np.minimum(spec.depth_at(gap_xy), t - FLOOR_SKIN_M)))

    def top_z(face: int | None, x: float, y: float) -> float:
        """Height of the solid's top over (x, y) in a face (None: outside the part)."""
        kind = kinds[face] if face is not None else "through"
        return 0.0 if kind == "material" else floor_z[_key(x, y)] if kind == "gap" else -t

    builder = _MeshBuilder()
    for i, (face, kind) in enumerate(zip(faces, kinds)):
        if kind == "through":
            continue
        triangles = _triangulate(face)
        builder.surface(triangles, lambda x, y, i=i: top_z(i, x, y), True,
                        top_uv if kind == "material" else gap_uv)
        builder.surface(triangles, lambda x, y: -t, False, side_uv)

    # Walk every face's rings with the face on the left; an edge's right side is the face that
    # walks it the other way, or the outside of the part.
    owner: dict[tuple, int] = {}
    heights: dict[tuple, set[float]] = {}
    edges = []
    for i, face in enumerate(faces):
        for ring in (face.exterior, *face.interiors):
            coords = np.asarray(ring.coords)
            for (ax, ay), (bx, by) in zip(coords[:-1], coords[1:]):
                a, b = _key(ax, ay), _key(bx, by)
                owner[(a, b)] = i
                edges.append((i, a, b))
                heights.setdefault(a, {-t}).add(top_z(i, *a))
    for i, a, b in edges:
        j = owner.get((b, a))
        if j is not None and j < i:
            continue
        za_i, zb_i, za_j, zb_j = top_z(i, *a), top_z(i, *b), top_z(j, *a), top_z(j, *b)
        if za_i == za_j and zb_i == zb_j:
            continue
        if za_i >= za_j and zb_i >= zb_j:
            high, low, p, q = i, j, a, b
        elif za_i <= za_j and zb_i <= zb_j:
            high, low, p, q = j, i, b, a
        else:
            raise ValueError(f"faces {i} and {j} cross in height along the edge {a}–{b}")

        def span(v, high=high, low=low):
            lo, hi = top_z(low, *v), top_z(high, *v)
            return sorted(z for z in heights[v] if lo <= z <= hi)

        # A wall down into a gap takes the gap's shade; the part's sides (also below a floor
        # that runs off the part) the side colour.
        builder.wall(p, q, span(p), span(q), gap_uv if low is not None else side_uv)
    mesh = builder.mesh()
    check_watertight(mesh)
    return mesh


def check_watertight(mesh: TriMesh) -> None:
    """Raises unless every edge is shared by exactly two faces that traverse it oppositely."""
    directed = np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]],
                               mesh.faces[:, [2, 0]]])
    keys, counts = np.unique(directed, axis=0, return_counts=True)
    if np.any(counts != 1):
        raise ValueError(f"mesh has {int(np.sum(counts != 1))} edges used twice in one direction")
    reverse = {tuple(k) for k in keys}
    missing = [tuple(k) for k in keys if (k[1], k[0]) not in reverse]
    if missing:
        raise ValueError(f"mesh has {len(missing)} boundary edges, e.g. vertices {missing[0]}")


# --- texture ---------------------------------------------------------------------------------

def _value_noise(rng: np.random.Generator, shape: tuple[int, int], octaves: int = 5) -> np.ndarray:
    """Zero-mean fractal noise in about [-1, 1]: the mottling of a printed or cast surface."""
    h, w = shape
    total = np.zeros(shape, np.float32)
    amplitude, cell = 1.0, max(h, w) / 4
    for _ in range(octaves):
        gh, gw = int(np.ceil(h / cell)) + 2, int(np.ceil(w / cell)) + 2
        grid = rng.standard_normal((gh, gw)).astype(np.float32)
        up = cv2.resize(grid, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)
        total += amplitude * up[:h, :w]
        amplitude *= 0.55
        cell = max(cell / 2.2, 1.5)
    return total / (np.abs(total).max() + 1e-9)


def _to_pixels(points_m: np.ndarray, spec: StructureSpec) -> np.ndarray:
    """Structure-frame points → continuous top-face texture pixel coordinates (column, row)."""
    sx, sy = spec.size_m[0], spec.size_m[1]
    col = (points_m[:, 0] + sx / 2) * TEXTURE_PX_PER_M - 0.5
    row = (sy / 2 - points_m[:, 1]) * TEXTURE_PX_PER_M - 0.5
    return np.stack([col, row], axis=1)


def rasterize(geometry, spec: StructureSpec, shape: tuple[int, int]) -> np.ndarray:
    """Anti-aliased coverage (0..1, float32) of a shapely (multi)polygon on the top-face texture."""
    shift = 4
    mask = np.zeros(shape, np.uint8)
    polys = list(geometry.geoms) if hasattr(geometry, "geoms") else [geometry]
    for poly in polys:
        if poly.is_empty:
            continue
        rings = [poly.exterior, *poly.interiors]
        pts = [np.round(_to_pixels(np.asarray(r.coords), spec) * (1 << shift)).astype(np.int32)
               for r in rings]
        cv2.fillPoly(mask, [pts[0]], 255, lineType=cv2.LINE_AA, shift=shift)
        if len(pts) > 1:
            cv2.fillPoly(mask, pts[1:], 0, lineType=cv2.LINE_AA, shift=shift)
    return mask.astype(np.float32) / 255.0


def _place_photo(layer: PhotoLayer, spec: StructureSpec, shape: tuple[int, int],
                 interpolation: int) -> tuple[np.ndarray, np.ndarray]:
    """A placed photo resampled onto the top-face texture: its colours (0..1) and its crack
    mask's coverage (0..1, 0 outside the photo's rectangle)."""
    sx, sy = spec.size_m[0], spec.size_m[1]
    k_col = layer.m_per_px[0] * TEXTURE_PX_PER_M
    k_row = layer.m_per_px[1] * TEXTURE_PX_PER_M
    col0 = (layer.center_m[0] - layer.size_m[0] / 2 + sx / 2) * TEXTURE_PX_PER_M
    row0 = (sy / 2 - layer.center_m[1] - layer.size_m[1] / 2) * TEXTURE_PX_PER_M
    # Pixel-edge coordinates scale exactly; OpenCV indexes pixel centres, half a pixel in.
    warp = np.array([[k_col, 0.0, col0 + 0.5 * k_col - 0.5],
                     [0.0, k_row, row0 + 0.5 * k_row - 0.5]])
    size = (shape[1], shape[0])
    colours = cv2.warpAffine(layer.image.astype(np.float32) / 255.0, warp, size,
                             flags=interpolation, borderMode=cv2.BORDER_REPLICATE)
    coverage = cv2.warpAffine(layer.mask.astype(np.float32), warp, size, flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return colours, np.clip(coverage, 0.0, 1.0)


def render_texture(spec: StructureSpec) -> np.ndarray:
    """The atlas as an RGB uint8 image."""
    width, height, top = _atlas_size(spec)
    rng = np.random.default_rng(spec.texture_seed)
    base = np.asarray(spec.color, np.float32)
    mottling = _value_noise(rng, (top, width))
    speckle = rng.standard_normal((top, width)).astype(np.float32)
    speckle = cv2.GaussianBlur(speckle, (0, 0), 0.8)
    shade = 1.0 + 0.07 * mottling + 0.03 * speckle / (speckle.std() + 1e-9)
    if spec.photo is not None:
        image = _place_photo(spec.photo.layer, spec, (top, width), cv2.INTER_CUBIC)[0]
    else:
        image = base[None, None, :] * shade[:, :, None]
    for stain in spec.stains:
        disk = Polygon(shapely.Point(stain.center_m).buffer(stain.radius_m, quad_segs=16))
        alpha = rasterize(disk, spec, (top, width))
        alpha = cv2.GaussianBlur(alpha, (0, 0), stain.radius_m * TEXTURE_PX_PER_M * 0.3)
        alpha *= stain.opacity * (0.7 + 0.3 * mottling)
        image = image * (1 - alpha[..., None]) + np.asarray(stain.color) * alpha[..., None]
    for fake in spec.fakes:
        alpha = rasterize(fake.outline(), spec, (top, width))
        paint = np.asarray(fake.color, np.float32) * (1.0 + 0.05 * mottling[..., None])
        image = image * (1 - alpha[..., None]) + paint * alpha[..., None]
    for layer in spec.photo_fakes:
        paint, alpha = _place_photo(layer, spec, (top, width), cv2.INTER_LINEAR)
        image = image * (1 - alpha[..., None]) + paint * alpha[..., None]
    band = np.empty((BAND_PX, width, 3), np.float32)
    band[:, : width // 2] = base * GAP_SHADE
    band[:, width // 2:] = base * 0.9
    atlas = np.concatenate([image, band], axis=0)
    assert atlas.shape[0] == height
    return (np.clip(atlas, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)


# --- files -----------------------------------------------------------------------------------

def write_obj(path: Path, mesh: TriMesh, material: str, texture_name: str) -> None:
    mtl = path.with_suffix(".mtl")
    mtl.write_text(f"newmtl {material}\nKa 1 1 1\nKd 1 1 1\nKs 0.05 0.05 0.05\nNs 10\n"
                   f"map_Kd {texture_name}\n")
    normals, normal_index = np.unique(np.round(mesh.normals, 9), axis=0, return_inverse=True)
    uvs, uv_index = np.unique(np.round(mesh.uvs.reshape(-1, 2), 9), axis=0, return_inverse=True)
    uv_index = uv_index.reshape(-1, 3)
    lines = [f"mtllib {mtl.name}", f"o {material}"]
    lines += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in mesh.vertices]
    lines += [f"vt {u:.9f} {v:.9f}" for u, v in uvs]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in normals]
    lines.append(f"usemtl {material}")
    for f, (a, b, c) in enumerate(mesh.faces):
        n = normal_index.reshape(-1)[f] + 1
        ta, tb, tc = uv_index[f] + 1
        lines.append(f"f {a + 1}/{ta}/{n} {b + 1}/{tb}/{n} {c + 1}/{tc}/{n}")
    path.write_text("\n".join(lines) + "\n")


def _rings(polygon: Polygon) -> dict:
    return {"exterior": np.asarray(polygon.exterior.coords).round(7).tolist(),
            "interiors": [np.asarray(r.coords).round(7).tolist() for r in polygon.interiors]}


def _polygons(geometry) -> list[dict]:
    polys = list(geometry.geoms) if hasattr(geometry, "geoms") else [geometry]
    return [_rings(p) for p in polys if not p.is_empty]


def _mark_record(kind: str, index: int, mark: Mark) -> dict:
    return {"id": f"{kind}{index}", "kind": kind,
            "centreline_m": mark.points_m.round(7).tolist(),
            "widths_m": mark.widths_m.round(7).tolist(),
            "length_m": round(mark.length_m(), 7),
            "outline_m": _polygons(mark.outline())}


def _photo_records(kind: str, first: int, layer: PhotoLayer, source: str) -> list[dict]:
    records = []
    for k, edge in enumerate(layer.centrelines()):
        records.append({"id": f"{kind}{first + k}", "kind": kind, "source": source,
                        "centreline_m": edge["centreline_m"].round(7).tolist(),
                        "widths_m": edge["widths_m"].round(7).tolist(),
                        "length_m": round(edge["length_m"], 7),
                        "outline_m": [_rings(p) for p in edge["outline"]]})
    return records


def ground_truth(spec: StructureSpec) -> dict:
    """The structure's ground truth (structure frame, metres): real cracks and fakes with their
    centrelines, per-point widths (and depths, for real cracks) and outlines; the gap regions
    with their deepest cut; and notes on what the build left out of its inputs."""
    regions = gap_regions(spec)
    through = unary_union([r for r, _, cut in regions if cut]) if regions else Polygon()
    t = spec.thickness_m
    cracks = []
    for i, crack in enumerate(spec.cracks):
        record = _mark_record("real", i, crack)
        cut = bool(through.intersects(crack.outline()))
        # Not cut through, the deepest floor keeps its skin (see the module docstring).
        deepest = t if cut else t - FLOOR_SKIN_M
        record.update(depth_m=min(crack.depth_m, deepest),
                      depths_m=np.minimum(crack.depths_m, deepest).round(7).tolist(),
                      through=cut)
        cracks.append(record)
    if spec.photo is not None:
        for record in _photo_records("real", len(cracks), spec.photo.layer, "photo"):
            depth = spec.photo.depth_m
            record.update(depth_m=depth, depths_m=[depth] * len(record["centreline_m"]),
                          through=False)
            cracks.append(record)
    fakes = []
    for i, fake in enumerate(spec.fakes):
        record = _mark_record("fake", i, fake)
        record["color"] = list(fake.color)
        fakes.append(record)
    for i, layer in enumerate(spec.photo_fakes):
        for record in _photo_records("fake", len(fakes), layer, f"photo_fakes[{i}]"):
            record["color"] = list(layer.crack_color())
            fakes.append(record)
    return {
        "name": spec.name,
        "frame": "S: origin at the centre of the top face, x along size[0], z up; metres",
        "size_m": list(spec.size_m),
        "real_cracks": cracks,
        "fakes": fakes,
        "gap_regions": [{"depth_m": d, "through": cut, **_rings(r)} for r, d, cut in regions],
        "notes": spec.notes(),
    }


def write_sdf(path: Path, model_name: str, obj_name: str, mass_kg: float, com: np.ndarray,
              size_m: tuple[float, float, float]) -> None:
    sx, sy, t = size_m
    ixx, iyy, izz = (mass_kg / 12 * v for v in (sy**2 + t**2, sx**2 + t**2, sx**2 + sy**2))
    path.write_text(f"""<?xml version="1.0"?>
<!-- Generated by drake_crack.structures.build; do not edit by hand. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{model_name}">
    <link name="structure">
      <inertial>
        <pose>{com[0]:.9g} {com[1]:.9g} {com[2]:.9g} 0 0 0</pose>
        <mass>{mass_kg:.9g}</mass>
        <inertia><ixx>{ixx:.9g}</ixx><ixy>0</ixy><ixz>0</ixz><iyy>{iyy:.9g}</iyy><iyz>0</iyz><izz>{izz:.9g}</izz></inertia>
      </inertial>
      <visual name="visual">
        <geometry><mesh><uri>{obj_name}</uri></mesh></geometry>
      </visual>
      <collision name="collision">
        <geometry><mesh><uri>{obj_name}</uri></mesh></geometry>
        <drake:proximity_properties>
          <drake:rigid_hydroelastic/>
          <drake:mu_dynamic>{FRICTION}</drake:mu_dynamic>
          <drake:mu_static>{FRICTION}</drake:mu_static>
          <drake:relaxation_time>{RELAXATION_TIME_S}</drake:relaxation_time>
          <drake:hunt_crossley_dissipation>0</drake:hunt_crossley_dissipation>
        </drake:proximity_properties>
      </collision>
    </link>
  </model>
</sdf>
""")


def build_structure(spec: StructureSpec, out_dir: str | Path) -> StructureFiles:
    """Writes ``<name>.obj/.mtl``, ``<name>_texture.png``, ``<name>.sdf``, ``ground_truth.json``
    and the spec itself into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mesh = build_mesh(spec)
    files = StructureFiles(name=spec.name, folder=out, obj=out / f"{spec.name}.obj",
                           texture=out / f"{spec.name}_texture.png", sdf=out / f"{spec.name}.sdf",
                           ground_truth=out / "ground_truth.json")
    cv2.imwrite(str(files.texture), cv2.cvtColor(render_texture(spec), cv2.COLOR_RGB2BGR))
    write_obj(files.obj, mesh, spec.name, files.texture.name)
    write_sdf(files.sdf, files.model_name, files.obj.name, mesh.volume_m3() * PLA_DENSITY_KG_M3,
              mesh.centroid_m(), spec.size_m)
    (out / f"{spec.name}.yaml").write_text(spec.to_yaml())
    files.ground_truth.write_text(json.dumps(ground_truth(spec), indent=1))
    return files


def structure_files(spec: StructureSpec) -> StructureFiles:
    """The built files of a spec, from the cache when the same spec was built before."""
    photos = [spec.photo.layer] if spec.photo is not None else []
    photos += list(spec.photo_fakes)
    # A photo edited in place makes a different structure.
    digest = hashlib.sha256((spec.to_yaml() + f"builder={BUILDER_VERSION}"
                             + "".join(layer.sha256 for layer in photos)).encode()
                            ).hexdigest()[:12]
    folder = cache_dir() / "structures" / f"{spec.name}-{digest}"
    files = StructureFiles(name=spec.name, folder=folder, obj=folder / f"{spec.name}.obj",
                           texture=folder / f"{spec.name}_texture.png",
                           sdf=folder / f"{spec.name}.sdf",
                           ground_truth=folder / "ground_truth.json")
    if files.ground_truth.exists():
        return files
    # Build beside the final folder and move it in whole, so an interrupted build is never
    # reused; each build has its own staging folder, because sweep workers on one machine build
    # the same new structure at the same time, and the first to finish wins.
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f"{folder.name}.", suffix=".partial",
                                    dir=folder.parent))
    try:
        build_structure(spec, staging)
        try:
            staging.rename(folder)
        except OSError:
            if not files.ground_truth.exists():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return files
