"""A sweep's independent jobs — bench runs, data-set samples — one after another in this process,
or as Ray tasks on a local Ray (``workers`` processes on this machine) or on a cluster
(``ray_address``, e.g. one started with ``ray start --head`` on a workstation and
``ray start --address=HOST:6379`` on the others; docs/scaling.md).

A job is a module-level function and its keyword arguments; the sweep returns, per job key, its
value or the traceback it raised (one failing job never stops the others), with a progress bar
over the jobs. Each Ray task asks for ``cpus_per_job`` CPUs and pins torch's and OpenMP's
threads to them (``OMP_NUM_THREADS``, ``torch.set_num_threads``): the jobs of one machine do not
fight over its cores. Ctrl-C cancels what has not finished and raises ``SweepInterrupted``
holding what has. Ray is an optional extra (``pip install -e .[cluster]``); without it a sweep
runs with one worker in this process.
"""

from __future__ import annotations

import os
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable

from tqdm import tqdm

from drake_crack.errors import InputError

# How often the driver looks for finished Ray tasks (s): a job takes seconds to minutes.
POLL_S = 1.0


@dataclass(frozen=True)
class JobResult:
    key: str
    value: Any = None
    error: str = ""                  # the job's traceback; empty when it finished

    @property
    def ok(self) -> bool:
        return not self.error


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: ``results`` holds the jobs that finished (by key)."""

    def __init__(self, results: dict[str, JobResult]):
        super().__init__(f"interrupted: {len(results)} jobs finished")
        self.results = results


def _pinned(function: Callable, kwargs: dict, threads: int) -> tuple[Any, str]:
    """Runs one job on ``threads`` threads; returns (value, "") or (None, traceback)."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    import torch

    torch.set_num_threads(threads)
    return _caught(function, kwargs)


def _caught(function: Callable, kwargs: dict) -> tuple[Any, str]:
    try:
        return function(**kwargs), ""
    except Exception:  # a job's failure is its result: the sweep goes on
        return None, traceback.format_exc()


def _serial(function: Callable, jobs: list[tuple[str, dict]], bar: tqdm,
            recycle_every: int | None) -> dict[str, JobResult]:
    results: dict[str, JobResult] = {}
    try:
        if recycle_every and len(jobs) > recycle_every:
            # Jobs that leave memory behind run in a process replaced every recycle_every jobs.
            threads = os.cpu_count() or 1
            with ProcessPoolExecutor(1, max_tasks_per_child=recycle_every) as pool:
                outcomes = pool.map(_pinned, *zip(*[(function, kw, threads) for _, kw in jobs]))
                for (key, _), (value, error) in zip(jobs, outcomes):
                    results[key] = _done(bar, JobResult(key, value, error))
        else:
            for key, kwargs in jobs:
                value, error = _caught(function, kwargs)
                results[key] = _done(bar, JobResult(key, value, error))
    except KeyboardInterrupt:
        raise SweepInterrupted(results) from None
    return results


def _done(bar: tqdm, result: JobResult) -> JobResult:
    if not result.ok:
        bar.write(f"job {result.key} failed: {result.error.strip().splitlines()[-1]}")
    bar.update()
    return result


def _ray():
    try:
        import ray
    except ImportError:
        raise InputError("--workers/--ray-address: Ray is not installed; install the cluster "
                         "extra (pip install -e '.[cluster]') or use --workers 1") from None
    return ray


def _on_ray(function: Callable, jobs: list[tuple[str, dict]], bar: tqdm, workers: int,
            ray_address: str | None, cpus_per_job: int | None,
            recycle_every: int | None) -> dict[str, JobResult]:
    ray = _ray()
    if cpus_per_job is None:
        cpus_per_job = 1 if ray_address else max((os.cpu_count() or 1) // workers, 1)
    cpus = cpus_per_job
    started_here = not ray.is_initialized()
    if started_here:
        if ray_address:
            ray.init(address=ray_address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers * cpus, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=cpus, max_retries=0, max_calls=recycle_every or 0,
                      runtime_env={"env_vars": {"OMP_NUM_THREADS": str(cpus)}})(_pinned)
    pending = {task.remote(function, kwargs, cpus): key for key, kwargs in jobs}
    results: dict[str, JobResult] = {}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            for ref in ready:
                key = pending.pop(ref)
                try:
                    value, error = ray.get(ref)
                except Exception:  # the worker itself died (out of memory, killed)
                    value, error = None, traceback.format_exc()
                results[key] = _done(bar, JobResult(key, value, error))
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise SweepInterrupted(results) from None
    finally:
        if started_here:
            ray.shutdown()
    return results


def run_jobs(function: Callable, jobs: list[tuple[str, dict]], workers: int = 1,
             ray_address: str | None = None, cpus_per_job: int | None = None,
             desc: str = "jobs", unit: str = "job",
             recycle_every: int | None = None) -> dict[str, JobResult]:
    """Runs ``function(**kwargs)`` for every ``(key, kwargs)`` of ``jobs``; returns the results
    by key in the jobs' order. ``workers`` 1 without ``ray_address``: in this process (one
    after another); else on Ray. ``cpus_per_job``: each Ray task's CPUs (default: this machine's
    cores shared by the workers, or 1 on a cluster). ``recycle_every``: a worker process is
    replaced after this many jobs (jobs that leave memory behind)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--workers: must be an integer >= 1, got {workers!r}")
    keys = [key for key, _ in jobs]
    if len(set(keys)) != len(keys):
        raise InputError("jobs: every job needs its own key")
    with tqdm(total=len(jobs), desc=desc, unit=unit) as bar:
        if workers == 1 and not ray_address:
            results = _serial(function, jobs, bar, recycle_every)
        else:
            results = _on_ray(function, jobs, bar, workers, ray_address, cpus_per_job,
                              recycle_every)
    return {key: results[key] for key in keys}
