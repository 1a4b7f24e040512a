"""The run folder of ``drake-crack inspect``: made fresh for each run, and its ``status.json``
kept true from the first step to the last.

A folder that already holds a run is refused (its ``manifest.jsonl`` would be appended to and
its touches counted twice) unless the caller asks to replace it; then only the run's own files
go. ``RunStatus`` writes ``status.json`` atomically at every stage, so whatever ends the run —
an error, Ctrl-C, SIGTERM, a kill — the file says where it was; the first three also say why.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import traceback
from pathlib import Path

from drake_crack.errors import InputError, RunInterrupted, writable_folder

STATUS_FILE = "status.json"
RUN_FILES = ("status.json", "metrics.json", "metrics_partial.json", "report.html",
             "meshcat.html", "contact_plan.png", "contact_plan.json", "arm_log.jsonl",
             "reconstruction.npz", "cracks.json", "cracks.geojson")
RUN_FOLDERS = ("touches", "passive", "emulator", "report_files")


def _state_of(path: Path) -> str:
    try:
        return str(json.loads(path.read_text()).get("state", "unknown"))
    except (OSError, ValueError, AttributeError):
        return "unreadable status"


def prepare_run_folder(out_dir: str | Path, overwrite: bool = False) -> Path:
    """``out_dir`` ready for a new run: made if missing; refused (``InputError`` naming
    ``--out``) when it holds a run and ``overwrite`` is off, or holds anything else; with
    ``overwrite`` the previous run's files are removed first."""
    out = writable_folder(out_dir, "--out")
    entries = list(out.iterdir())
    if not entries:
        return out
    status = out / STATUS_FILE
    if not status.exists():
        raise InputError(f"--out: {out} is not empty and holds no run (no {STATUS_FILE}); "
                         "choose a new or empty folder")
    if not overwrite:
        raise InputError(f"--out: {out} already holds a run ({STATUS_FILE}: "
                         f"{_state_of(status)}); pass --overwrite to replace it, or choose "
                         "another folder")
    for entry in entries:
        if entry.name in RUN_FOLDERS and entry.is_dir():
            shutil.rmtree(entry)
        elif entry.name in RUN_FILES:
            entry.unlink()
    return out


class RunStatus:
    """``status.json`` of one run: ``running`` (with the stage), then ``finished``, ``failed``
    or ``interrupted`` (with the stage it stopped in, the error and the touches on disk)."""

    def __init__(self, out: Path, method: str):
        self._out = out
        self._path = out / STATUS_FILE
        self._method = method
        self._started = time.time()
        self.stage = "starting"
        self._write({"state": "running"})

    def _write(self, fields: dict) -> None:
        record = {**fields, "method": self._method, "stage": self.stage,
                  "started": self._started, "updated": time.time()}
        tmp = self._path.with_name(self._path.name + ".tmp")
        tmp.write_text(json.dumps(record, indent=1))
        os.replace(tmp, self._path)

    def at(self, stage: str) -> None:
        self.stage = stage
        self._write({"state": "running"})

    def finished(self, wall_s: float) -> None:
        self._write({"state": "finished", "wall_s": wall_s})

    def stopped(self, error: BaseException) -> None:
        """The run ended early with ``error`` (an exception, Ctrl-C, a termination signal)."""
        if isinstance(error, RunInterrupted):
            fields = {"state": "interrupted", "signal": error.signal_name}
        elif isinstance(error, KeyboardInterrupt):
            fields = {"state": "interrupted", "signal": "SIGINT"}
        else:
            fields = {"state": "failed", "error": f"{type(error).__name__}: {error}",
                      "traceback": traceback.format_exception(error)}
        touches = self._out / "touches"
        fields["stopped_in"] = self.stage
        fields["touches_on_disk"] = (len(list(touches.glob("touch_*.npz")))
                                     if touches.exists() else 0)
        self._write(fields)
