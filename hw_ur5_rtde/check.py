"""``drake-crack robot-check``: connect, print what a first run needs to see, disconnect."""

from __future__ import annotations

import numpy as np


def robot_check_report(driver) -> tuple[str, bool]:
    """Connect ``driver`` (an ``ArmDriver``), read health and one state sample, close it; return
    the report and whether the arm is ready. The driver's faults (not reachable, not allowed,
    protective stop, …) propagate as its named exceptions."""
    with driver:
        health = driver.health()
        state = driver.state()
        lines = [f"controller version  {health.controller_version or '(unknown)'}",
                 f"robot mode          {health.robot_mode} {health.robot_mode_name}",
                 f"safety mode         {health.safety_mode} {health.safety_mode_name}",
                 f"program running     {health.program_running}",
                 f"protective stop     {health.protective_stop}",
                 f"emergency stop      {health.emergency_stop}",
                 "joints q (rad)      " + " ".join(f"{v:+.4f}" for v in state.q_rad),
                 "TCP [x y z] (m)     " + " ".join(f"{v:+.4f}" for v in state.tcp_pose[:3]),
                 "wrench [F N; T N·m] " + " ".join(f"{v:+.2f}" for v in state.wrench_N),
                 f"stream age (s)      {health.stream_age_s:.3f}"]
        if not health.ok:
            lines.append("NOT READY: the arm must be powered, brakes released, in remote "
                         "control, with no protective or emergency stop")
        return "\n".join(lines), bool(health.ok) and bool(np.all(np.isfinite(state.q_rad)))
