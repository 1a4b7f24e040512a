"""General crack geometry (depths that differ between and along cracks) and structures made from
labelled photos: the mesh, the texture, the ground truth, the spec's errors, the spec generator
and the bench's folder of specs. Every photo here is drawn by the test."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import shapely
import yaml

from conftest import first_hit_z, read_obj
from drake_crack.evaluation.bench import expand_structures
from drake_crack.errors import InputError
from drake_crack.structures.build import (TEXTURE_PX_PER_M, TriMesh, build_mesh,
                                          build_structure, check_watertight, ground_truth,
                                          render_texture)
from drake_crack.structures.photo_specs import write_photo_specs
from drake_crack.structures.spec import StructureSpecError, load_spec, parse_spec

CROSSING = {
    "name": "x01", "size": [0.12, 0.08, 0.012], "color": [0.7, 0.7, 0.7],
    "cracks": [{"points": [[-0.04, 0.0], [0.04, 0.0]], "width": 0.002, "depth": 0.009},
               {"points": [[0.0, -0.03], [0.0, 0.03]], "width": 0.0015, "depth": 0.003}],
}
PHOTO_PX = (160, 240)                      # rows, columns: 0.5 mm a pixel on a 120 × 80 mm part


def _mesh(spec) -> tuple[np.ndarray, np.ndarray]:
    mesh = build_mesh(spec)
    check_watertight(mesh)
    return mesh.vertices, mesh.faces


def test_crossing_cracks_of_different_depths_each_keep_their_floor():
    spec = parse_spec(CROSSING)
    vertices, faces = _mesh(spec)
    along_x = np.column_stack([np.linspace(-0.035, -0.004, 12), np.zeros(12)])
    along_y = np.column_stack([np.zeros(12), np.linspace(0.004, 0.027, 12)])
    np.testing.assert_allclose(first_hit_z(vertices, faces, along_x), -0.009, atol=1e-7)
    np.testing.assert_allclose(first_hit_z(vertices, faces, along_y), -0.003, atol=1e-7)
    # Where they cross, the deeper floor wins.
    assert first_hit_z(vertices, faces, np.array([[0.0, 0.0]]))[0] == pytest.approx(-0.009)
    gt = ground_truth(spec)
    assert [c["depth_m"] for c in gt["real_cracks"]] == [0.009, 0.003]
    assert len(gt["gap_regions"]) == 1 and gt["gap_regions"][0]["depth_m"] == 0.009


def test_a_crack_tapers_to_its_tip():
    spec = parse_spec({**CROSSING, "cracks": [
        {"points": [[-0.04, 0.0], [0.0, 0.005], [0.04, 0.0]], "width": [0.002, 0.0015, 0.0006],
         "depth": [0.008, 0.004, 0.0005]}]})
    vertices, faces = _mesh(spec)
    crack = spec.cracks[0]
    line = shapely.LineString(crack.points_m)
    s = np.linspace(0.002, line.length - 0.002, 25)
    points = np.array([line.interpolate(d).coords[0] for d in s])
    expected = np.interp(s, [0.0, line.length / 2, line.length], [0.008, 0.004, 0.0005])
    # Sampled at the outline's vertices (≤ 0.5 mm apart): within the change over a segment.
    np.testing.assert_allclose(-first_hit_z(vertices, faces, points), expected, atol=1e-4)
    record = ground_truth(spec)["real_cracks"][0]
    assert record["depths_m"] == [0.008, 0.004, 0.0005] and record["depth_m"] == 0.008


def test_a_through_trunk_with_a_shallow_branch_builds_and_keeps_a_floor():
    spec = parse_spec({**CROSSING, "cracks": [
        {"points": [[-0.04, 0.0], [0.04, 0.0]], "width": 0.002, "depth": 0.012},
        {"points": [[0.0, 0.0], [0.0, 0.03]], "width": 0.001, "depth": 0.002}]})
    vertices, faces = _mesh(spec)
    z = first_hit_z(vertices, faces, np.array([[-0.03, 0.0], [0.0, 0.02]]))
    assert -0.012 < z[0] < -0.0119 and z[1] == pytest.approx(-0.002)


def _draw_photo(folder, stem: str, seed: int, speck: bool = False):
    """A grey 'concrete' photo with a dark crack: a wavy line that runs off the right edge, a
    branch, a closed loop (a hole of material inside the gap) and, when asked, a speck."""
    rng = np.random.default_rng(seed)
    rows, cols = PHOTO_PX
    image = rng.integers(110, 170, (rows, cols, 3), dtype=np.uint8)
    mask = np.zeros((rows, cols), np.uint8)
    x = np.arange(20, cols)
    y = (rows * 0.45 + 12 * np.sin(x / 25.0 + seed)).astype(np.int32)
    cv2.polylines(mask, [np.column_stack([x, y]).astype(np.int32)], False, 255, 4)
    cv2.line(mask, (120, int(y[100])), (150, rows - 25), 255, 3)
    cv2.circle(mask, (60, 40), 14, 255, 3)
    if speck:
        mask[rows - 10, 10] = 255
    image[mask > 0] = (40, 38, 36)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    (folder / "masks").mkdir(exist_ok=True)
    cv2.imwrite(str(folder / "images" / f"{stem}.jpg"), image)
    cv2.imwrite(str(folder / "masks" / f"{stem}.png"), mask)
    return mask > 0


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    root = tmp_path_factory.mktemp("photos")
    masks = {stem: _draw_photo(root, stem, seed, speck=stem == "a")
             for seed, stem in enumerate(["a", "b", "c"])}
    return root, masks


def _photo_spec(root, **extra) -> dict:
    return {"name": "pa", "size": [0.12, 0.08, 0.012],
            "photo": {"image": "images/a.jpg", "mask": "masks/a.png", "depth": 0.005}, **extra}


def _top_face_gap(vertices, faces, shape, size) -> np.ndarray:
    """Pixels (at the photo's pixel centres) not covered by the top face z = 0."""
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    top = (np.abs(corners[:, :, 2]).max(axis=1) < 1e-12) & (normals[:, 2] > 0)
    covered = shapely.union_all([shapely.Polygon(c[:, :2]) for c in corners[top]])
    rows, cols = shape
    x = -size[0] / 2 + (np.arange(cols) + 0.5) * size[0] / cols
    y = size[1] / 2 - (np.arange(rows) + 0.5) * size[1] / rows
    xx, yy = np.meshgrid(x, y)
    return ~shapely.contains_xy(covered, xx, yy)


def test_a_photo_structure_cuts_its_mask_and_paints_its_fake(photos, tmp_path):
    root, masks = photos
    data = _photo_spec(root, photo_fakes=[{"image": "images/b.jpg", "mask": "masks/b.png",
                                           "crop": [0, 0, 100, 55], "at": [-0.03, -0.02],
                                           "size": [0.05, 0.0275]}])
    (root / "pa.yaml").write_text(yaml.safe_dump(data))
    spec = load_spec(root / "pa.yaml")
    assert spec.notes() and "dropped 1 speck" in spec.notes()[0]
    files = build_structure(spec, tmp_path / "built")
    vertices, faces = read_obj(files.obj)
    check_watertight(TriMesh(vertices, faces, np.zeros((len(faces), 3)),
                             np.zeros((len(faces), 3, 2))))
    gap = _top_face_gap(vertices, faces, PHOTO_PX, spec.size_m)
    label = masks["a"].copy()
    label[PHOTO_PX[0] - 10, 10] = False                 # the speck is dropped
    iou = (gap & label).sum() / (gap | label).sum()
    assert iou >= 0.95, iou
    gt = json.loads(files.ground_truth.read_text())
    assert gt["notes"] == spec.notes()
    real, fakes = gt["real_cracks"], gt["fakes"]
    assert len(real) >= 3 and fakes and all(r["source"] == "photo" for r in real)
    # The loop's hole is material: a gap region with an interior ring.
    assert any(region["interiors"] for region in gt["gap_regions"])
    # Ground-truth centrelines lie in the cut gap, at the photo's depth.
    centre = np.concatenate([np.array(r["centreline_m"]) for r in real])
    z = first_hit_z(vertices, faces, centre[::5])
    np.testing.assert_allclose(z, -0.005, atol=1e-7)
    widths_mm = np.concatenate([r["widths_m"] for r in real]) * 1e3
    assert 1.0 <= np.median(widths_mm) <= 2.5          # lines 3–4 px of 0.5 mm
    # The painted fake is colour only: its centreline meets the flat top face, and is dark.
    fake_centre = np.concatenate([np.array(f["centreline_m"]) for f in fakes])
    np.testing.assert_allclose(first_hit_z(vertices, faces, fake_centre[::5]), 0.0, atol=1e-9)
    texture = render_texture(spec).astype(float).mean(axis=2)
    sx, sy = spec.size_m[:2]
    cols = ((fake_centre[:, 0] + sx / 2) * TEXTURE_PX_PER_M).astype(int)
    rows = ((sy / 2 - fake_centre[:, 1]) * TEXTURE_PX_PER_M).astype(int)
    assert np.median(texture[rows, cols]) < 0.5 * np.median(texture)


def test_photo_paths_are_relative_to_the_spec_and_the_cache_follows_the_photo(photos, tmp_path,
                                                                              monkeypatch):
    from drake_crack.structures.build import structure_files

    root, _ = photos
    folder = tmp_path / "mine"
    (folder / "masks").mkdir(parents=True)
    (folder / "images").mkdir()
    for kind, suffix in (("images", "jpg"), ("masks", "png")):
        (folder / kind / f"a.{suffix}").write_bytes((root / kind / f"a.{suffix}").read_bytes())
    (folder / "pa.yaml").write_text(yaml.safe_dump(_photo_spec(folder)))
    spec = load_spec(folder / "pa.yaml")
    assert spec.photo.layer.image_path == (folder / "images" / "a.jpg").resolve()
    # The spec's copy in the build folder loads the same photo from anywhere.
    files = build_structure(spec, tmp_path / "built")
    again = load_spec(files.folder / "pa.yaml")
    assert again.photo.layer.image_path == spec.photo.layer.image_path
    # A mask edited in place makes another structure in the cache.
    monkeypatch.setenv("DRAKE_CRACK_CACHE", str(tmp_path / "cache"))
    before = structure_files(spec).folder
    mask = cv2.imread(str(folder / "masks" / "a.png"), cv2.IMREAD_GRAYSCALE)
    mask[5:9, 100:140] = 255
    cv2.imwrite(str(folder / "masks" / "a.png"), mask)
    after = structure_files(load_spec(folder / "pa.yaml")).folder
    assert before != after and before.exists() and after.exists()


def _fake(**extra) -> list[dict]:
    return [{"image": "images/b.jpg", "mask": "masks/b.png", **extra}]


@pytest.mark.parametrize("change, field", [
    (lambda d, bad: d["photo"].update(image="images/missing.jpg"), "photo.image"),
    (lambda d, bad: d["photo"].update(mask=str(bad / "small.png")), "photo.mask"),
    (lambda d, bad: d["photo"].update(mask=str(bad / "empty.png")), "photo.mask"),
    (lambda d, bad: d["photo"].update(mask=str(bad / "full.png")), "photo.mask"),
    (lambda d, bad: d.update(size=[0.12, 0.06, 0.012]), "size"),
    (lambda d, bad: d["photo"].update(scale=0.0), "photo.scale"),
    (lambda d, bad: d["photo"].update(scale=0.001), "size"),
    (lambda d, bad: d["photo"].update(depth=0.012), "photo.depth"),
    (lambda d, bad: d["photo"].update(depth=-0.001), "photo.depth"),
    (lambda d, bad: d["photo"].update(min_area=1.0), "photo.mask"),
    (lambda d, bad: d["photo"].pop("depth"), "photo.depth"),
    (lambda d, bad: d["photo"].update(image=3), "photo.image"),
    (lambda d, bad: d["photo"].update(image="a\0b.jpg"), "photo.image"),
    (lambda d, bad: d.update(photo="images/a.jpg"), "photo"),
    (lambda d, bad: d.update(photo_fakes=["images/b.jpg"]), "photo_fakes[0]"),
    (lambda d, bad: d.update(photo_fakes=_fake(at=[0.0, 0.0], size=[0.0, 0.02])),
     "photo_fakes[0].size[0]"),
    (lambda d, bad: d.update(photo_fakes=_fake(at=[0.05, 0.0], size=[0.06, 0.04])),
     "photo_fakes[0].at"),
    (lambda d, bad: d.update(photo_fakes=_fake(at=[0.0, 0.0], size=[0.06, 0.04])),
     "photo_fakes[0].at"),
    (lambda d, bad: d.update(photo_fakes=_fake(crop=[0, 0, 500, 10], at=[0.0, 0.0],
                                               size=[0.06, 0.04])), "photo_fakes[0].crop"),
])
def test_bad_photo_specs_fail_naming_the_field(photos, tmp_path, change, field):
    root, _ = photos
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((10, 10), np.uint8))
    cv2.imwrite(str(tmp_path / "empty.png"), np.zeros(PHOTO_PX, np.uint8))
    cv2.imwrite(str(tmp_path / "full.png"), np.full(PHOTO_PX, 255, np.uint8))
    data = json.loads(json.dumps(_photo_spec(root)))
    change(data, tmp_path)
    with pytest.raises(StructureSpecError) as error:
        parse_spec(data, base_dir=root)
    assert str(error.value).startswith(field + ":"), str(error.value)


def test_a_mask_with_an_alpha_channel_reads_its_colour_channels(photos, tmp_path):
    root, masks = photos
    grey = cv2.imread(str(root / "masks" / "a.png"), cv2.IMREAD_GRAYSCALE)
    rgba = np.dstack([grey, grey, grey, np.full_like(grey, 255)])
    cv2.imwrite(str(tmp_path / "a_rgba.png"), rgba)
    data = _photo_spec(root)
    data["photo"] = {**data["photo"], "image": str(root / "images" / "a.jpg"),
                     "mask": str(tmp_path / "a_rgba.png")}
    spec = parse_spec(data)
    np.testing.assert_array_equal(spec.photo.layer.mask, load_spec_mask(root))


def load_spec_mask(root):
    data = _photo_spec(root)
    return parse_spec(data, base_dir=root).photo.layer.mask


def test_make_photo_structures_writes_a_spec_per_photo(photos, tmp_path):
    root, _ = photos
    run = lambda *args: subprocess.run([sys.executable, "-m", "drake_crack.cli", *args],
                                       capture_output=True, text=True)
    out = tmp_path / "specs"
    done = run("make-photo-structures", "--images", str(root / "images"), "--masks",
               str(root / "masks"), "--out", str(out), "--n", "2", "--seed", "3")
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.glob("*.yaml")) == ["pa.yaml", "pb.yaml"]
    first, second = load_spec(out / "pa.yaml"), load_spec(out / "pb.yaml")
    assert not first.has_fakes and second.has_fakes            # a fake on every second one
    assert "fake from photo" in done.stdout and "dropped 1 speck" in done.stdout
    assert np.isclose(second.size_m[0] / second.size_m[1], PHOTO_PX[1] / PHOTO_PX[0])
    # Seeded: the same folder and seed write the same specs.
    again = list(write_photo_specs([(s, root / "images" / f"{s}.jpg",
                                     root / "masks" / f"{s}.png") for s in "abc"],
                                    tmp_path / "again", 2, 3))
    assert again[1].path.read_text() == (out / "pb.yaml").read_text()
    done = run("make-structure", str(out / "pa.yaml"), "--out", str(tmp_path / "built"))
    assert done.returncode == 0, done.stderr
    assert "note: photo.mask: dropped 1 speck" in done.stdout
    bad = run("make-photo-structures", "--images", str(tmp_path / "none"), "--masks",
              str(root / "masks"), "--out", str(out))
    assert bad.returncode == 2 and "images folder not found" in bad.stderr


def test_bench_takes_a_folder_of_specs(tmp_path):
    (tmp_path / "b.yaml").write_text("x")
    (tmp_path / "a.yaml").write_text("x")
    (tmp_path / "notes.txt").write_text("x")
    assert expand_structures(["s01", str(tmp_path)]) == [
        "s01", str(tmp_path / "a.yaml"), str(tmp_path / "b.yaml")]
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no"):
        expand_structures([str(tmp_path / "empty")])
    from drake_crack.evaluation.bench import run_bench

    with pytest.raises(InputError, match="more than one spec is named s01"):
        run_bench(("s01", "models/structures/s01.yaml"), (0,), (), tmp_path / "bench")


def test_the_tactile_data_set_touches_a_folder_of_photo_structures(photos, tmp_path):
    """``make-dataset tactile --structures DIR``: the folder's specs are touched like the
    procedural structures, their real crack outlines labelled under the pad, split by
    structure (two of three photos train, one test)."""
    from dataclasses import replace

    from drake_crack.tactile.dataset import TactileDatasetParams, make_tactile_dataset

    root, _ = photos
    specs = tmp_path / "specs"
    list(write_photo_specs([(s, root / "images" / f"{s}.jpg", root / "masks" / f"{s}.png")
                            for s in "abc"], specs, None, 0))
    params = replace(TactileDatasetParams(), structures=0, touches_per_structure=3,
                     edge_touches=0, spec_dir=str(specs))
    out = make_tactile_dataset(tmp_path / "tactile", params)
    names = {}
    for side in ("train", "test"):
        metas = [json.loads(p.read_text()) for p in (out / side / "meta").iterdir()]
        names[side] = {m["structure"] for m in metas}
        cracked = [m for m in metas if m["crack_fraction"] > 0]
        assert cracked and all((out / side / "references" / f"{m['structure_seed']}_"
                                f"{m['touch']:03d}.png").exists() for m in metas)
    assert names == {"train": {"pa", "pb"}, "test": {"pc"}}
    summary = json.loads((out / "dataset.json").read_text())
    assert summary["train_images"] + summary["test_images"] == 9 and not summary["failed"]
