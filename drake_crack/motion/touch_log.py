"""Touch records: what each press captured, kept in memory and written to the run folder as it
happens (a crash mid-run keeps every captured touch)."""

from __future__ import annotations

import json
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# The reason of a touch whose every press latched but whose GelSight frame showed no contact.
NO_CONTACT = "no_contact"


@dataclass(frozen=True)
class TouchRecord:
    """One touch. Poses are 4×4 homogeneous matrices (metres); X_WE is the *measured* flange
    pose, X_WF_target the pad-face pose that was asked for. ``image``/``height_map`` are the
    GelSight capture (None when no press latched with success: a force cap, a travel limit, a
    skipped target). ``contact_fraction``: the share of the pad the capture shows in contact;
    ``presses``: how many presses it took (a frame showing no contact is pressed again);
    ``true_press_force_N``: the true force at the capture (simulation only, else NaN);
    ``captured_still``: the capture came after the arm stood still for the dwell, its force the
    dwell's mean (else the settle timeout passed: one sample). ``surface_offset_m``: where the
    press found the surface, along the target's normal from the planned surface (m, + deeper:
    the measured pad face less the gel's indentation; NaN without a capture); ``hopped``: the
    press started at the hop's clearance above the surface the previous touch found (the
    sequencer's ``motion.hop_clearance_m``), not at the standoff. A touch whose last press still
    showed no contact keeps its frame but is not ``captured``: it is evidence of nothing."""

    index: int
    target_id: int
    edge: int                       # -1 when the target is not on a planned edge (passive scan)
    label: str
    reason: str                     # the detector's reason, or why the target was skipped
    force_N: float
    t_start_s: float                # robot (simulated) time the touch began
    t_contact_s: float
    t_end_s: float
    wall_s: float                   # wall-clock seconds the touch took to simulate
    q: np.ndarray
    X_WE: np.ndarray
    X_WF_target: np.ndarray
    wrench_W: np.ndarray
    image: np.ndarray | None = None
    press_force_N: float = 0.0      # along the pad normal at the capture, less the tare
    height_map: np.ndarray | None = None
    contact_fraction: float = float("nan")
    presses: int = 0
    true_press_force_N: float = float("nan")
    captured_still: bool = False
    surface_offset_m: float = float("nan")
    hopped: bool = False

    @property
    def captured(self) -> bool:
        return self.image is not None and self.reason != NO_CONTACT

    @property
    def robot_s(self) -> float:
        return self.t_end_s - self.t_start_s

    def summary(self) -> dict:
        return {"index": self.index, "target_id": self.target_id, "edge": self.edge,
                "label": self.label, "reason": self.reason, "force_N": round(self.force_N, 3),
                "t_start_s": round(self.t_start_s, 4), "t_contact_s": round(self.t_contact_s, 4),
                "t_end_s": round(self.t_end_s, 4), "robot_s": round(self.robot_s, 4),
                "wall_s": round(self.wall_s, 3), "captured": self.captured,
                "q": np.round(self.q, 6).tolist(), "X_WE": np.round(self.X_WE, 7).tolist(),
                "X_WF_target": np.round(self.X_WF_target, 7).tolist(),
                "wrench_W": np.round(self.wrench_W, 4).tolist(),
                "press_force_N": round(self.press_force_N, 3),
                "contact_fraction": _rounded(self.contact_fraction, 4), "presses": self.presses,
                "true_press_force_N": _rounded(self.true_press_force_N, 3),
                "captured_still": self.captured_still,
                "surface_offset_m": _rounded(self.surface_offset_m, 6), "hopped": self.hopped}


def _rounded(value: float, digits: int) -> float | None:
    """JSON has no NaN: an unknown value is null."""
    return None if np.isnan(value) else round(float(value), digits)


@dataclass(frozen=True)
class TouchLog:
    """An append-only list of records. Appending returns a new log sharing the old records, and
    copying (Drake clones abstract state on every update) shares them too: records are never
    mutated, so a touch's 1.2 MB height map is never copied."""

    records: tuple[TouchRecord, ...] = ()

    def appended(self, record: TouchRecord) -> "TouchLog":
        return TouchLog(self.records + (record,))

    def __deepcopy__(self, memo) -> "TouchLog":
        return TouchLog(self.records)


@dataclass
class TouchWriter:
    """Writes ``touches/touch_NNN.png`` (the tactile image), ``touches/touch_NNN.npz`` (poses,
    joints, wrench, height map) and appends ``touches/manifest.jsonl`` per record.

    With ``background`` (an arm streaming from the Diagram's loop) the files are written in
    order on a worker thread — compressing a touch takes ~0.2 s on busy cores, half the stream's
    stall limit; ``flush`` waits for them, and the interpreter joins the worker before it exits
    however the run ends, so nothing queued is lost."""

    run_dir: Path | None
    written: list[Path] = field(default_factory=list)
    background: bool = False
    _worker: ThreadPoolExecutor | None = field(default=None, repr=False)
    _queued: list[Future] = field(default_factory=list, repr=False)

    def write(self, record: TouchRecord) -> None:
        if self.run_dir is None:
            return
        if not self.background:
            self._write_now(record)
            return
        if self._worker is None:
            self._worker = ThreadPoolExecutor(max_workers=1)
        self._queued.append(self._worker.submit(self._write_now, record))

    def flush(self) -> None:
        """Waits until every record handed in is on disk (re-raising a failed write)."""
        queued, self._queued = self._queued, []
        for future in queued:
            future.result()

    def _write_now(self, record: TouchRecord) -> None:
        folder = Path(self.run_dir) / "touches"
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"touch_{record.index:03d}.npz"
        arrays = {"q": record.q, "X_WE": record.X_WE, "X_WF_target": record.X_WF_target,
                  "wrench_W": record.wrench_W}
        if record.height_map is not None:
            arrays["height_map"] = record.height_map
        if record.image is not None:
            import cv2

            arrays["image"] = record.image
            cv2.imwrite(str(path.with_suffix(".png")), cv2.cvtColor(record.image,
                                                                    cv2.COLOR_RGB2BGR))
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
        with open(folder / "manifest.jsonl", "a") as manifest:
            manifest.write(json.dumps({**record.summary(), "file": path.name}) + "\n")
        self.written.append(path)


def load_touches(run_dir: str | Path) -> list[TouchRecord]:
    """Reads back the records of a run folder (also of a run that stopped part-way)."""
    folder = Path(run_dir) / "touches"
    records = []
    manifest = folder / "manifest.jsonl"
    if not manifest.exists():
        return records
    for line in manifest.read_text().splitlines():
        meta = json.loads(line)
        data = np.load(folder / meta["file"])
        records.append(TouchRecord(
            index=meta["index"], target_id=meta["target_id"], edge=meta["edge"],
            label=meta["label"], reason=meta["reason"], force_N=meta["force_N"],
            t_start_s=meta["t_start_s"], t_contact_s=meta["t_contact_s"],
            t_end_s=meta["t_end_s"], wall_s=meta["wall_s"], q=data["q"], X_WE=data["X_WE"],
            X_WF_target=data["X_WF_target"], wrench_W=data["wrench_W"],
            image=data["image"] if "image" in data else None,
            press_force_N=meta.get("press_force_N", 0.0),
            height_map=data["height_map"] if "height_map" in data else None,
            contact_fraction=_known(meta.get("contact_fraction")),
            presses=meta.get("presses", 0),
            true_press_force_N=_known(meta.get("true_press_force_N")),
            captured_still=meta.get("captured_still", False),
            surface_offset_m=_known(meta.get("surface_offset_m")),
            hopped=meta.get("hopped", False)))
    return records


def _known(value) -> float:
    return float("nan") if value is None else float(value)


def timing_summary(records: tuple[TouchRecord, ...] | list[TouchRecord], run_robot_s: float,
                   run_wall_s: float) -> dict:
    """Robot (simulated) and wall seconds per touch and for the run, and the real-time factor."""
    captured = [r for r in records if r.captured]
    robot = [r.robot_s for r in captured]
    wall = [r.wall_s for r in captured]
    return {"touches": len(records), "captured": len(captured),
            "run_robot_s": round(run_robot_s, 3), "run_wall_s": round(run_wall_s, 3),
            "real_time_factor": round(run_robot_s / run_wall_s, 3) if run_wall_s > 0 else None,
            "robot_s_per_touch_median": round(float(np.median(robot)), 3) if robot else None,
            "wall_s_per_touch_median": round(float(np.median(wall)), 3) if wall else None}
