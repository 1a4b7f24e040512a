import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from shapely.geometry import LineString, Point
from shapely.ops import unary_union

from conftest import first_hit_z, read_obj
from drake_crack.structures.build import (build_structure, check_watertight, gap_regions,
                                                 render_texture, TEXTURE_PX_PER_M, BAND_PX,
                                                 build_mesh, TriMesh)
from drake_crack.structures.spec import (DEFAULT_NAMES, RandomSpecRanges, StructureSpecError,
                                         parse_spec, random_spec, resolve_spec)

SPEC = {
    "name": "t01", "size": [0.15, 0.10, 0.012], "color": [0.78, 0.76, 0.72],
    "cracks": [{"points": [[-0.05, 0.0], [-0.02, 0.004], [0.01, -0.002]], "width": 0.0015,
                "depth": 0.012},
               {"points": [[0.02, -0.03], [0.05, -0.02]], "width": [0.001, 0.002],
                "depth": 0.004}],
    "fakes": [{"points": [[0.02, 0.03], [0.06, 0.028]], "width": 0.002,
               "color": [0.1, 0.1, 0.1]}],
}


@pytest.fixture(scope="module", params=DEFAULT_NAMES)
def built_default(request, tmp_path_factory):
    spec = resolve_spec(request.param)
    return spec, build_structure(spec, tmp_path_factory.mktemp(request.param))


def test_ten_defaults_five_without_and_five_with_fakes():
    specs = [resolve_spec(n) for n in DEFAULT_NAMES]
    assert [len(s.fakes) > 0 for s in specs] == [False] * 5 + [True] * 5
    assert all(len(s.cracks) >= 1 for s in specs)


def test_default_obj_is_watertight_with_normals_and_texture_coordinates(built_default):
    spec, files = built_default
    vertices, faces = read_obj(files.obj)
    mesh = TriMesh(vertices, faces, np.zeros((len(faces), 3)), np.zeros((len(faces), 3, 2)))
    check_watertight(mesh)
    text = files.obj.read_text()
    assert "\nvn " in text and "\nvt " in text and "mtllib" in text
    # The enclosed volume is the part less the cut gaps.
    expected = np.prod(spec.size_m) - sum(r.area * d for r, d, _ in gap_regions(spec))
    assert mesh.volume_m3() == pytest.approx(expected, rel=1e-6)


def test_default_ground_truth_matches_geometry(built_default):
    spec, files = built_default
    vertices, faces = read_obj(files.obj)
    gt = json.loads(files.ground_truth.read_text())
    assert len(gt["real_cracks"]) == len(spec.cracks) and len(gt["fakes"]) == len(spec.fakes)
    for crack in gt["real_cracks"]:
        line = np.array(crack["centreline_m"])
        # A ray cast down onto the centreline finds no top surface: it falls into the gap.
        samples = np.concatenate([np.linspace(a, b, 5, endpoint=False)
                                  for a, b in zip(line[:-1], line[1:])])
        z = first_hit_z(vertices, faces, samples)
        expected_floor = -crack["depth_m"] if not crack["through"] else np.nan
        assert np.all(np.isnan(z) | (z < -1e-6)), crack["id"]
        if crack["through"]:
            assert np.all(np.isnan(z)), crack["id"]
        else:
            np.testing.assert_allclose(z, expected_floor, atol=1e-7)
    # Away from every crack outline the ray meets the top face (painted fakes are flat).
    gaps = unary_union([c.outline() for c in spec.cracks]).buffer(0.001)
    rng = np.random.default_rng(0)
    sx, sy, _ = spec.size_m
    points = rng.uniform([-sx / 2 + 0.001, -sy / 2 + 0.001], [sx / 2 - 0.001, sy / 2 - 0.001],
                         (200, 2))
    points = np.array([p for p in points if not gaps.contains(Point(p))])
    fake_points = np.concatenate([np.array(f["centreline_m"]) for f in gt["fakes"]] or
                                 [np.zeros((0, 2))])
    z = first_hit_z(vertices, faces, np.concatenate([points, fake_points]))
    np.testing.assert_allclose(z, 0.0, atol=1e-9)


def test_gap_is_cut_where_the_spec_says_and_fakes_are_only_paint(tmp_path):
    spec = parse_spec(SPEC)
    files = build_structure(spec, tmp_path)
    vertices, faces = read_obj(files.obj)
    z = first_hit_z(vertices, faces, np.array([[-0.02, 0.004], [0.035, -0.025], [0.04, 0.029]]))
    assert np.isnan(z[0])                       # through crack: no surface at all
    assert z[1] == pytest.approx(-0.004)        # partial crack: the floor at its depth
    assert z[2] == pytest.approx(0.0)           # painted fake: the top face
    texture = render_texture(spec).astype(float).mean(axis=2)
    row = int(round((0.05 - 0.029) * TEXTURE_PX_PER_M))
    col = int(round((0.04 + 0.075) * TEXTURE_PX_PER_M))
    assert texture[row, col] < 0.3 * texture[row - 60, col]      # the paint is dark
    assert texture.shape[0] == int(round(0.10 * TEXTURE_PX_PER_M)) + BAND_PX
    assert files.sdf.exists() and files.texture.exists()
    assert yaml.safe_load((tmp_path / "t01.yaml").read_text())["name"] == "t01"


@pytest.mark.parametrize("change, field", [
    (lambda s: s["cracks"][0].update(width=-0.001), "cracks[0].width"),
    (lambda s: s["cracks"][1].update(width=[0.001, -0.002]), "cracks[1].width[1]"),
    (lambda s: s["cracks"][1].update(width=[0.001]), "cracks[1].width"),
    (lambda s: s["cracks"][0].update(points=[[-0.05, 0.0], [0.0, 0.0], [-0.02, 0.01],
                                             [-0.02, -0.01]]), "cracks[0].points"),
    (lambda s: s["cracks"][0].update(points=[[-0.05, 0.0], [0.2, 0.0]]), "cracks[0].points"),
    (lambda s: s["fakes"][0].update(points=[[0.02, 0.03], [0.074, 0.03]]), "fakes[0].points"),
    (lambda s: s["cracks"][0].update(depth=0.0), "cracks[0].depth"),
    (lambda s: s["cracks"][1].update(depth=[0.004, 0.0]), "cracks[1].depth[1]"),
    (lambda s: s["cracks"][1].update(depth=[0.004]), "cracks[1].depth"),
    (lambda s: s["cracks"][0].update(colour=1), "cracks[0].colour"),
    (lambda s: s.update(size=[0.15, 0.1]), "size"),
    (lambda s: s.update(color=[1.2, 0.5, 0.5]), "color[0]"),
    (lambda s: s.pop("name"), "name"),
    (lambda s: s["fakes"][0].pop("color"), "fakes[0].color"),
])
def test_bad_specs_fail_naming_the_field(change, field):
    spec = json.loads(json.dumps(SPEC))
    change(spec)
    with pytest.raises(StructureSpecError) as error:
        parse_spec(spec)
    assert str(error.value).startswith(field + ":"), str(error.value)


def test_resolve_accepts_a_default_name_or_a_path(tmp_path):
    assert resolve_spec("s03").name == "s03"
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(SPEC))
    assert resolve_spec(str(path)).name == "t01"
    with pytest.raises(StructureSpecError, match="neither a default structure"):
        resolve_spec("s99")
    with pytest.raises(StructureSpecError, match="not found"):
        resolve_spec(str(tmp_path / "missing.yaml"))


@pytest.mark.parametrize("seed", range(12))
def test_random_specs_are_valid_and_within_ranges(seed):
    spec = random_spec(1000 + seed)
    assert 1 <= len(spec.cracks) and len(spec.fakes) <= 3
    ranges = RandomSpecRanges()
    for marks, (lo, hi) in ((spec.cracks, ranges.width_m), (spec.fakes, ranges.fake_width_m)):
        for mark in marks:
            assert np.all((mark.widths_m >= lo - 1e-9) & (mark.widths_m <= hi + 1e-9))
    for crack in spec.cracks:
        # Wider cracks run deeper (to the part's thickness, where they are cut through).
        assert crack.depths_m.min() >= min(spec.size_m[2],
                                           ranges.depth_per_width * crack.widths_m.max()) - 1e-5
    mesh = build_mesh(spec)
    check_watertight(mesh)
    assert random_spec(1000 + seed).to_yaml() == spec.to_yaml()     # deterministic per seed


def test_the_generator_draws_its_stated_width_range():
    """0.1–10 mm log-uniform by default: the two decades equally often; a given range and the
    uniform law are honoured; branches and points along a crack vary in width."""
    rng = np.random.default_rng(0)
    ranges = RandomSpecRanges()
    w = np.array([ranges.draw_width_m(rng) for _ in range(4000)])
    assert ranges.width_m == (0.0001, 0.010) and w.min() >= 0.0001 and w.max() <= 0.010
    assert 0.46 < np.mean(w < 0.001) < 0.54
    assert 0.46 < np.mean(w < 0.0001 * 10 ** 0.5) * 2 < 0.54     # half a decade, a quarter
    uniform = RandomSpecRanges(width_m=(0.002, 0.005), width_distribution="uniform")
    u = np.array([uniform.draw_width_m(rng) for _ in range(4000)])
    assert u.min() >= 0.002 and u.max() <= 0.005 and 0.46 < np.mean(u < 0.0035) < 0.54
    widest, narrowest, tapered, branch_differs = [], [], False, False
    for seed in range(1000, 1060):
        spec = random_spec(seed)
        widths = [c.widths_m for c in spec.cracks]
        widest.append(max(x.max() for x in widths))
        narrowest.append(min(x.min() for x in widths))
        tapered |= any(np.ptp(x) > 0 for x in widths)
        regions = gap_regions(spec)
        if len(regions) < len(spec.cracks):
            branch_differs |= len({round(float(x.mean()), 6) for x in widths}) > 1
    assert min(narrowest) < 0.0003 and max(widest) > 0.006
    assert tapered and branch_differs
    spec = random_spec(7, ranges=uniform)
    assert all(np.all((c.widths_m >= 0.002) & (c.widths_m <= 0.005)) for c in spec.cracks)


def _branch_separations_m(ranges: RandomSpecRanges, seeds: range) -> tuple[np.ndarray, int, int]:
    """How far each branch lies from its crack 8 mm after the fork (m); the branches; the marks."""
    separations, n_marks = [], 0
    for seed in seeds:
        cracks = random_spec(seed, ranges=ranges).cracks
        n_marks += len(cracks)
        for branch in cracks:
            for crack in cracks:
                # A branch starts on a point of its crack's polyline, not at its start.
                on_crack = np.linalg.norm(crack.points_m - branch.points_m[0], axis=1).min() < 1e-9
                if (crack is not branch and on_crack
                        and not np.allclose(crack.points_m[0], branch.points_m[0])):
                    separations.append(LineString(crack.points_m).distance(
                        LineString(branch.points_m).interpolate(0.008)))
    return np.array(separations), len(separations), n_marks


def test_shallow_branches_run_alongside_their_crack():
    """By default a branch leaves its crack at 0.5–1.2 rad (8 mm on it is over 3 mm away); with
    every crack branched and every branch shallow, the arms run 1–2 mm apart (s09's fork)."""
    default, _, _ = _branch_separations_m(RandomSpecRanges(), range(1000, 1040))
    assert default.min() > 0.003
    forks = RandomSpecRanges(branch_probability=1.0, shallow_branch_share=1.0)
    shallow, n_branches, n_marks = _branch_separations_m(forks, range(1000, 1040))
    assert 2 * n_branches == n_marks                       # every crack has its branch
    assert np.median(shallow) < 0.002 and np.mean(shallow < 0.003) > 0.8


@pytest.mark.parametrize("field, value, message", [
    ("branch_probability", 1.5, "branch_probability: must be within 0-1, got 1.5"),
    ("shallow_branch_share", -0.1, "shallow_branch_share: must be within 0-1, got -0.1"),
    ("shallow_branch_angle_rad", (0.3, 0.1),
     "shallow_branch_angle_rad: must be two numbers 0 < low <= high, got (0.3, 0.1)"),
    ("width_m", (0.003, 0.001), "width_m: must be two numbers 0 < low <= high, got (0.003, 0.001)"),
    ("width_distribution", "normal", "width_distribution: must be one of log-uniform, uniform"),
    ("depth_per_width", -1.0, "depth_per_width: must be >= 0, got -1")])
def test_bad_generator_ranges_are_named(field, value, message):
    with pytest.raises(StructureSpecError, match=re.escape(message)):
        RandomSpecRanges(**{field: value})


def test_random_structures_cover_branched_curved_and_straight_cracks():
    kinds = set()
    for seed in range(1000, 1040):
        spec = random_spec(seed)
        regions = gap_regions(spec)
        if len(regions) < len(spec.cracks):
            kinds.add("branched")
        for crack in spec.cracks:
            # Straight cracks zig-zag about their chord only by the fracture jitter.
            p, a, b = crack.points_m, crack.points_m[0], crack.points_m[-1]
            t = (b - a) / np.linalg.norm(b - a)
            off_chord = np.abs((p - a) @ np.array([-t[1], t[0]])).max()
            if off_chord < 0.0025:
                kinds.add("straight")
            elif off_chord > 0.004:
                kinds.add("curved")
    assert kinds == {"branched", "curved", "straight"}
    assert random_spec(1001, with_fakes=False).fakes == ()
    assert len(random_spec(1001, with_fakes=True).fakes) >= 1


def test_cli_builds_a_spec_and_a_random_structure(tmp_path):
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(yaml.safe_dump(SPEC))
    run = lambda *args: subprocess.run([sys.executable, "-m", "drake_crack.cli", *args],
                                       capture_output=True, text=True)
    done = run("make-structure", str(spec_path), "--out", str(tmp_path / "a"))
    assert done.returncode == 0, done.stderr
    assert {"t01.obj", "t01.mtl", "t01_texture.png", "t01.sdf", "ground_truth.json"} <= {
        p.name for p in (tmp_path / "a").iterdir()}
    done = run("random-structure", "--seed", "1234", "--out", str(tmp_path / "b"))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "b" / "ground_truth.json").exists()
    done = run("random-structure", "--seed", "1234", "--spec-only", "--out",
               str(tmp_path / "w.yaml"), "--crack-widths-mm", "4", "6")
    assert done.returncode == 0, done.stderr
    widths = [np.ravel(c["width"]) for c in yaml.safe_load((tmp_path / "w.yaml").read_text())[
        "cracks"]]
    assert all(np.all((w >= 0.004) & (w <= 0.006)) for w in widths)
    done = run("random-structure", "--seed", "1234", "--out", str(tmp_path / "x"),
               "--crack-widths-mm", "6", "4")
    assert done.returncode == 2 and "--crack-widths-mm: must be 0 < LOW <= HIGH, got 6 4" in (
        done.stderr)
    bad = json.loads(json.dumps(SPEC))
    bad["cracks"][0]["width"] = -1
    spec_path.write_text(yaml.safe_dump(bad))
    done = run("make-structure", str(spec_path), "--out", str(tmp_path / "c"))
    assert done.returncode == 2 and "cracks[0].width: must be > 0" in done.stderr


def _build_in_cache(spec_yaml: str) -> str:
    from drake_crack.structures.build import structure_files

    return str(structure_files(parse_spec(yaml.safe_load(spec_yaml))).folder)


def test_workers_building_one_new_structure_at_once_all_get_it(tmp_path, monkeypatch):
    """Sweep workers on one machine build the same new structure together: every one gets the
    finished folder, and no staging folder is left behind."""
    from concurrent.futures import ProcessPoolExecutor

    monkeypatch.setenv("DRAKE_CRACK_CACHE", str(tmp_path / "cache"))
    spec_yaml = yaml.safe_dump({**SPEC, "name": "raced"})
    with ProcessPoolExecutor(3) as pool:
        folders = list(pool.map(_build_in_cache, [spec_yaml] * 3))
    assert len(set(folders)) == 1
    folder = Path(folders[0])
    assert (folder / "ground_truth.json").exists() and (folder / "raced.obj").exists()
    assert [p.name for p in folder.parent.iterdir()] == [folder.name]


def test_cli_draws_shallow_forks_and_names_a_bad_share(tmp_path):
    run = lambda *args: subprocess.run([sys.executable, "-m", "drake_crack.cli", *args],
                                       capture_output=True, text=True)
    out = tmp_path / "fork.yaml"
    done = run("random-structure", "--seed", "1003", "--spec-only", "--out", str(out),
               "--branch-probability", "1", "--shallow-branch-share", "1")
    assert done.returncode == 0, done.stderr
    assert out.read_text().startswith("# drake-crack random-structure --seed 1003 --fakes any "
                                      "--branch-probability 1 --shallow-branch-share 1\n")
    forks = RandomSpecRanges(branch_probability=1.0, shallow_branch_share=1.0)
    drawn = random_spec(1003, ranges=forks).to_yaml()
    assert yaml.safe_load(out.read_text()) == yaml.safe_load(drawn)
    done = run("random-structure", "--seed", "1003", "--spec-only", "--out", str(out),
               "--shallow-branch-share", "2")
    assert done.returncode != 0
    assert done.stderr.strip().splitlines()[-1] == ("drake-crack: error: --shallow-branch-share: "
                                                    "must be within 0-1, got 2")
