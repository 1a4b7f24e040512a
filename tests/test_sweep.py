"""Sweeps (``drake_crack.sweep``): one after another in this process, or on a local Ray with two
workers; the bench as a sweep gives the same figures either way."""

import os
import sys

import pytest
import yaml

from drake_crack.errors import InputError
from drake_crack.sweep import SweepInterrupted, run_jobs
from small_structure import SMALL

ray = pytest.importorskip("ray")


def square_unless_three(x: int) -> int:
    if x == 3:
        raise ValueError("three is refused")
    return x * x


def threads_and_pid() -> tuple[int, int]:
    import torch

    return torch.get_num_threads(), os.getpid()


def interrupted_at_two(x: int) -> int:
    if x == 2:
        raise KeyboardInterrupt
    return x


JOBS = [(str(x), {"x": x}) for x in range(5)]


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for the module (a sweep leaves a Ray it did not start running). This
    module's job functions travel by value: the workers cannot import a test module."""
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_a_failing_job_is_reported_and_the_others_finish_in_process():
    results = run_jobs(square_unless_three, JOBS)
    assert [r.value for r in results.values()] == [0, 1, 4, None, 16]
    assert not results["3"].ok and "ValueError: three is refused" in results["3"].error
    assert "square_unless_three" in results["3"].error          # the traceback, not a summary


def test_ctrl_c_keeps_the_finished_jobs():
    with pytest.raises(SweepInterrupted) as stop:
        run_jobs(interrupted_at_two, JOBS)
    assert {k: r.value for k, r in stop.value.results.items()} == {"0": 0, "1": 1}


def test_bad_sweeps_fail_naming_the_argument():
    with pytest.raises(InputError, match="--workers: must be an integer >= 1, got 0"):
        run_jobs(square_unless_three, JOBS, workers=0)
    with pytest.raises(InputError, match="its own key"):
        run_jobs(square_unless_three, JOBS + JOBS[:1])


def test_two_workers_on_a_local_ray_give_the_serial_results(local_ray):
    on_ray = run_jobs(square_unless_three, JOBS, workers=2)
    serial = run_jobs(square_unless_three, JOBS)
    assert [r.value for r in on_ray.values()] == [r.value for r in serial.values()]
    assert list(on_ray) == [key for key, _ in JOBS]
    assert not on_ray["3"].ok and "ValueError: three is refused" in on_ray["3"].error


def test_each_ray_job_gets_its_share_of_the_cores(local_ray):
    results = run_jobs(threads_and_pid, [(str(k), {}) for k in range(4)], workers=2)
    share = max((os.cpu_count() or 1) // 2, 1)
    assert {r.value[0] for r in results.values()} == {share}
    assert all(r.value[1] != os.getpid() for r in results.values())   # in the workers


def _without_wall_time(value):
    """A result less what the wall clock measured (the machine's, not the method's)."""
    if isinstance(value, dict):
        return {k: _without_wall_time(v) for k, v in value.items()
                if "wall" not in k and k != "real_time_factor"}
    if isinstance(value, list):
        return [_without_wall_time(v) for v in value]
    return value


def test_a_two_run_bench_on_ray_gives_the_serial_figures(local_ray, tmp_path):
    from drake_crack.evaluation.bench import run_bench

    spec = tmp_path / "tiny.yaml"
    spec.write_text(yaml.safe_dump(SMALL))
    serial = run_bench((str(spec),), (0, 1), (), tmp_path / "serial")
    on_ray = run_bench((str(spec),), (0, 1), (), tmp_path / "ray", workers=2)
    assert serial["failed"] == on_ray["failed"] == [] and len(on_ray["runs"]) == 2
    for key in ("table2", "table3", "edges", "cracks", "presses", "runs"):
        assert _without_wall_time(on_ray[key]) == _without_wall_time(serial[key]), key


def slow_square(x: int) -> int:
    import time

    time.sleep(0.5 * x)
    return x * x


def test_ctrl_c_on_ray_cancels_the_rest_and_keeps_the_finished(local_ray, monkeypatch):
    """Ctrl-C while the driver waits on Ray (simulated: the wait raises it once a job has
    finished): the finished jobs come back, the others are cancelled."""
    from drake_crack import sweep

    real_wait, finished = ray.wait, []

    def wait_then_interrupt(refs, **kwargs):
        if finished:
            raise KeyboardInterrupt
        ready, rest = real_wait(refs, **kwargs)
        finished.extend(ready)
        return ready, rest

    monkeypatch.setattr(ray, "wait", wait_then_interrupt)
    cancelled = []
    real_cancel = ray.cancel
    monkeypatch.setattr(ray, "cancel", lambda ref, **kw: (cancelled.append(ref),
                                                         real_cancel(ref, **kw)))
    with pytest.raises(sweep.SweepInterrupted) as stop:
        run_jobs(slow_square, [(str(x), {"x": x}) for x in range(6)], workers=2)
    assert len(stop.value.results) == 1 and all(r.ok for r in stop.value.results.values())
    assert len(cancelled) == 5


def test_a_bench_run_is_kept_only_for_the_same_weights_file_bytes(tmp_path, monkeypatch):
    """A finished run is resumed when its scenario, tactile and visual weights match — the
    weights by their bytes: a model replaced at the same path is run again."""
    import json

    from drake_crack.evaluation import bench
    from drake_crack.vision.model import weights_digest

    weights, vision = tmp_path / "tactile.safetensors", tmp_path / "vision.safetensors"
    weights.write_bytes(b"model one")
    vision.write_bytes(b"vision one")
    folder = tmp_path / "s01_0"
    folder.mkdir()
    kept = {"scenario": "diagrams/sim_default.yaml", "tactile_weights": str(weights),
            "tactile_weights_sha256": weights_digest(weights),
            "vision_weights_sha256": weights_digest(vision), "kept": True}
    (folder / "metrics.json").write_text(json.dumps(kept))
    runs = []
    monkeypatch.setattr(bench, "run_inspection", lambda *a, **k: runs.append(k) or {"new": True})
    job = lambda: bench.bench_job(None, "diagrams/sim_default.yaml", "s01", 0, "active",
                                  str(folder), str(weights), str(vision))
    assert job() == kept and not runs
    weights.write_bytes(b"model two")
    assert job() == {"new": True} and len(runs) == 1
    weights.write_bytes(b"model one")
    vision.write_bytes(b"vision two")
    assert job() == {"new": True} and len(runs) == 2
    assert runs[-1]["vision_weights"] == str(vision)
