"""The dashboard server's text protocol (port 29999): one command per line, one reply line each,
in the controller's wording. Commands a CB3 does not know (``safetystatus``,
``is in remote control``, ``get serial number``: 5.x only) are answered
``could not understand: '…'`` as on a CB3.
"""

from __future__ import annotations

from hw_ur5_rtde.emulator.control_script import PAUSED, PLAYING, STOPPED
from hw_ur5_rtde.emulator.controller import (
    ROBOT_MODE_IDLE, ROBOT_MODE_NAMES, ROBOT_MODE_POWER_OFF, ROBOT_MODE_RUNNING,
    SAFETY_MODE_NAMES, SAFETY_PROTECTIVE_STOP, Controller)

WELCOME = "Connected: Universal Robots Dashboard Server"
_RUNTIME_WORDS = {STOPPED: "STOPPED", PLAYING: "PLAYING", PAUSED: "PAUSED"}
_PROGRAM_NAME = "<unnamed>"


def polyscope_version_line(c: Controller) -> str:
    major, minor, bugfix, build = c.profile.version
    return f"URSoftware {major}.{minor}.{bugfix}.{build} (Mar 22 2022)"


def answer(c: Controller, line: str) -> tuple[str, bool]:
    """(reply, close the connection afterwards) for one command line."""
    cmd = line.strip()
    low = cmd.lower()
    e_series = c.profile.version[0] >= 5
    c.log("dashboard", command=cmd)
    if low == "robotmode":
        return f"Robotmode: {ROBOT_MODE_NAMES.get(c.robot_mode, 'UNKNOWN')}", False
    if low == "programstate":
        state = _RUNTIME_WORDS.get(c.script.runtime_state, "STOPPED")
        return f"{state} {_PROGRAM_NAME}", False
    if low == "running":
        return f"Program running: {'true' if c.script.running else 'false'}", False
    if low == "stop":
        if c.script.runtime_state == STOPPED:
            return "Failed to execute: stop", False
        c.script.stop("dashboard stop")
        return "Stopped", False
    if low == "pause":
        if c.script.runtime_state != PLAYING:
            return "Failed to execute: pause", False
        c.script.pause("dashboard pause")
        return "Pausing program", False
    if low == "play":
        if c.script.resume():
            return "Starting program", False
        return "Failed to execute: play", False
    if low.startswith("load "):
        name = cmd[5:].strip()
        if name.endswith(".urp"):
            return f"Loading program: {name}", False
        return f"File not found: {name}", False
    if low == "get loaded program":
        return "No program loaded", False
    if low == "polyscopeversion":
        return polyscope_version_line(c), False
    if low == "version" and e_series:
        major, minor, bugfix, build = c.profile.version
        return f"{major}.{minor}.{bugfix}.{build}", False
    if low == "safetymode":
        return f"Safetymode: {SAFETY_MODE_NAMES.get(c.safety_mode, 'UNDEFINED_SAFETY_MODE')}", False
    if low == "safetystatus" and e_series:
        name = SAFETY_MODE_NAMES.get(c.safety_mode, "UNDEFINED_SAFETY_MODE")
        return f"Safetystatus: {name}", False
    if low == "power on":
        if c.robot_mode == ROBOT_MODE_POWER_OFF:
            c.robot_mode = ROBOT_MODE_IDLE
        return "Powering on", False
    if low == "power off":
        c.robot_mode = ROBOT_MODE_POWER_OFF
        c.script.stop("power off")
        return "Powering off", False
    if low == "brake release":
        if c.robot_mode in (ROBOT_MODE_IDLE, ROBOT_MODE_RUNNING):
            c.robot_mode = ROBOT_MODE_RUNNING
        return "Brake releasing", False
    if low == "unlock protective stop":
        if c.safety_mode != SAFETY_PROTECTIVE_STOP:
            return "Protective stop releasing", False
        return c.unlock_protective_stop(), False
    if low == "close safety popup":
        return "closing safety popup", False
    if low == "close popup":
        return "closing popup", False
    if low.startswith("popup "):
        return "showing popup", False
    if low == "restart safety":
        c.restart_safety()
        return "Restarting safety", False
    if low == "is in remote control" and e_series:
        return "true", False
    if low == "get serial number" and e_series:
        return c.profile.serial_number, False
    if low == "get robot model":
        return "UR5", False
    if low == "isprogramsaved":
        return f"true {_PROGRAM_NAME}", False
    if low.startswith("addtolog "):
        return "Added log message", False
    if low == "shutdown":
        return "Shutting down", True
    if low == "quit":
        return "Disconnected", True
    return f"could not understand: '{cmd}'", False
