"""The UR5 arm driver over RTDE (ur_rtde), for a CB3 or an e-Series controller.

Frames and units: every pose and wrench is in the controller's base frame B (``kinematics``);
``X_BT`` is the TCP pose in B as a 4×4 transform, ``tcp_pose`` the same as UR's
``[x, y, z, rx, ry, rz]`` (m, rotation vector in rad); joint angles in rad, speeds in rad/s or m/s,
accelerations in rad/s² or m/s²; ``wrench_N`` is ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N·m) as the
controller reports ``actual_TCP_force`` — on a CB3 estimated from joint currents, on an e-Series
from the flange sensor.

Safety design:

- Only hosts in ``allowed_hosts`` are contacted; any other raises ``HostNotAllowed`` before a
  socket is opened.
- Speeds and accelerations are clamped to ``DriverLimits``; a guarded press's force cap never
  exceeds ``DriverLimits.force_cap_max_N``.
- The controller's RTDE watchdog is armed at connect and fed by the press and move loops, by
  every ``speed_joints`` / ``servo_joints`` call and, between operations, by a keep-alive thread.
  It is tight (``watchdog_hz``) while the arm moves under the driver's commands and loose
  (``idle_watchdog_hz``) while it rests between operations, where the only failure left to catch
  is a dead PC and a long computation holding Python's lock must not end the program. While a
  joint stream is open only the stream feeds it: a caller that stalls starves it, and past
  ``stream_stall_limit_s`` without a target the keep-alive stops the arm itself
  (``CommandStreamStalled``). After a fault it is no longer fed, so the controller stops the
  program (and the arm) even when the driver's own stop cannot get through.
- ur_rtde fails silently (``False`` returns, stale state after a lost connection). Every ``False``
  and every safety condition is turned into a ``RobotFault`` subclass — ``ConnectionLost``,
  ``StreamStalled`` (timestamp not advancing), ``ProtectiveStop``, ``EmergencyStop``,
  ``SafetyFault``, ``RobotNotReady``, ``ProgramNotRunning``, ``CommandRejected``,
  ``MotionIncomplete`` — raised after a best-effort stop.
- ur_rtde's waiting commands can block for up to 300 s when the stream is gone; the driver sends
  moves asynchronously, waits for them itself, and runs the commands that do wait (stops,
  ``zeroFtSensor``, ``setWatchdog``, the moves' handshake) in a helper thread with a timeout
  (ur_rtde releases the GIL while it waits).
- With ``log_path`` every command and result is appended as one JSON line, flushed per line.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np

from hw_ur5_rtde import kinematics as kin
from hw_ur5_rtde.arm import (BIT_PROTECTIVE, BIT_SAFEGUARD, BITS_EMERGENCY, BITS_FAULT, CONTACT,
                             FORCE_CAP, ROBOT_MODE_NAMES, ROBOT_MODE_RUNNING, RUNTIME_PLAYING,
                             SAFETY_MODE_NAMES, TIMEOUT, TRAVEL_LIMIT, ArmDriver, ArmHealth,
                             ArmState, DriverLimits, MoveResult, PressResult, controller_series)
from hw_ur5_rtde.errors import (CommandRejected, CommandStreamStalled, ConnectionLost,
                                EmergencyStop, HostNotAllowed, MotionIncomplete,
                                ProgramNotRunning, ProtectiveStop, RobotFault, RobotNotReady,
                                SafetyFault, StreamStalled)
from hw_ur5_rtde.json_log import JsonLinesLog
from hw_ur5_rtde.streaming import STALL_POLL_FRACTION, StreamingConfig, stall_limit_problem

# Streaming activities (the caller sends a command every control period).
_STREAMS = ("joint_speed", "joint_servo")
# How often a wait re-reads the receive stream (s): well under a 500 Hz sample.
_POLL_S = 0.0005
# Safety status bits that name why the arm stopped.
_BITS_STOP = BITS_EMERGENCY | BIT_PROTECTIVE | BIT_SAFEGUARD | BITS_FAULT


def _clamp(value: float | None, default: float, limit: float, what: str) -> float:
    v = default if value is None else float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{what} must be a positive number, got {value!r}")
    return min(v, limit)


class RtdeUr5Driver(ArmDriver):
    """A UR5 over RTDE. ``controller``: ``cb3`` or ``e-series``; ``frequency_hz``: the RTDE rate
    (None: the controller's, 125 Hz CB3 / 500 Hz e-Series); ``watchdog_hz``: the minimum rate the
    controller must see input updates at before it stops the program, while the arm moves;
    ``idle_watchdog_hz``: the same between operations; ``stall_timeout_s``: how long
    the RTDE timestamp may stand still before ``StreamStalled``; ``stream_stall_limit_s``: how long
    an open servo stream may go without a target before the driver stops the arm
    (``CommandStreamStalled``; below 1 / ``watchdog_hz``, so the driver acts before the
    controller's watchdog); ``command_timeout_s``: the longest a waiting ur_rtde command may take;
    ``log_path``: the JSON-lines log (None: no log)."""

    def __init__(self, host: str, allowed_hosts, controller: str = "cb3",
                 frequency_hz: float | None = None, limits: DriverLimits | None = None, *,
                 log_path=None, watchdog_hz: float = 2.0, idle_watchdog_hz: float = 0.1,
                 stall_timeout_s: float = 0.5,
                 stream_stall_limit_s: float = StreamingConfig.stall_limit_s,
                 command_timeout_s: float = 5.0):
        if controller not in ("cb3", "e-series"):
            raise ValueError(f"controller must be 'cb3' or 'e-series', got {controller!r}")
        if not (math.isfinite(watchdog_hz) and watchdog_hz > 0.0):
            raise ValueError(f"watchdog_hz must be > 0, got {watchdog_hz!r}")
        if not 0.0 < idle_watchdog_hz <= watchdog_hz:
            raise ValueError(f"idle_watchdog_hz must be in (0, watchdog_hz = {watchdog_hz:g}], "
                             f"got {idle_watchdog_hz!r}")
        problem = stall_limit_problem(stream_stall_limit_s, watchdog_hz)
        if problem:
            raise ValueError(f"stream_{problem}")
        self.host = str(host).strip()
        self.allowed_hosts = tuple(str(h).strip() for h in allowed_hosts)
        self.controller = controller
        self.frequency_hz = frequency_hz
        self.limits = limits or DriverLimits()
        self.watchdog_hz = float(watchdog_hz)
        self.idle_watchdog_hz = float(idle_watchdog_hz)
        self._watchdog_set_hz = 0.0
        self.stall_timeout_s = float(stall_timeout_s)
        self.stream_stall_limit_s = float(stream_stall_limit_s)
        self.command_timeout_s = float(command_timeout_s)
        self._check_host()
        self.log = JsonLinesLog(log_path)
        self._r = self._c = self._dashboard = None
        self.controller_version = ""
        # Serialises the commands that do not wait (servoJ, speedL/J, kicks) and the fault flag.
        self._lock = threading.RLock()
        # Serialises the commands that wait (stops, setWatchdog, the moves' handshake): ur_rtde's
        # control interface is not to be called by two threads at once. Kicks do not take it.
        self._command_lock = threading.Lock()
        self._last_wait_end = 0.0
        self._faulted = False
        self._stall_fault: CommandStreamStalled | None = None
        self._stuck_call: str | None = None
        self._waiting_since: float | None = None
        self._keepalive: threading.Thread | None = None
        self._keepalive_stop = threading.Event()
        self._last_t = -1.0
        self._last_t_wall = 0.0
        self._activity: str | None = None
        self._last_servo_wall = 0.0
        self._last_servo_q = np.zeros(6)

    # -- connection -------------------------------------------------------------------------
    def _check_host(self) -> None:
        allowed = {h.lower() for h in self.allowed_hosts}
        if self.host.lower() not in allowed:
            raise HostNotAllowed(f"host {self.host!r} is not in allowed_hosts "
                                 f"{list(self.allowed_hosts)}; nothing was contacted")

    def connect(self) -> None:
        """Open the receive and control interfaces (uploading ur_rtde's control script), check
        they really stream, read the controller version and arm the watchdog. On a connected
        driver (after a fault, say) it closes first: a fresh session."""
        self._check_host()
        if self._r is not None or self._c is not None:
            self.close()
        import dashboard_client
        import rtde_control
        import rtde_receive

        freq = -1.0 if self.frequency_hz is None else float(self.frequency_hz)
        self.log.write("connect", host=self.host, controller=self.controller, frequency_hz=freq,
                       limits=self.limits.__dict__, watchdog_hz=self.watchdog_hz)
        try:
            self._open(rtde_receive, rtde_control, dashboard_client, freq)
        except BaseException:
            self._teardown()
            raise
        self.log.write("connected", controller_version=self.controller_version,
                       series=controller_series(self.controller_version),
                       q_rad=self._r.getActualQ())

    def _open(self, rtde_receive, rtde_control, dashboard_client, freq: float) -> None:
        try:
            self._r = rtde_receive.RTDEReceiveInterface(self.host, freq)
        except RuntimeError as e:
            raise self._logged(ConnectionLost(f"RTDE receive interface to {self.host}: {e}"))
        # ur_rtde does not raise when the controller never streams: it reports not connected
        # and an empty joint vector.
        if not self._r.isConnected() or len(self._r.getActualQ()) != 6:
            raise self._logged(ConnectionLost(
                f"RTDE receive interface to {self.host} is not streaming (isConnected="
                f"{self._r.isConnected()}, actual_q={self._r.getActualQ()})"))
        try:
            self._c = rtde_control.RTDEControlInterface(self.host, freq)
        except RuntimeError as e:
            raise self._logged(ConnectionLost(f"RTDE control interface to {self.host}: {e}"))
        if not self._c.isConnected() or not self._c.isProgramRunning():
            raise self._logged(ProgramNotRunning(
                f"ur_rtde's control script did not start on {self.host} (isConnected="
                f"{self._c.isConnected()}, isProgramRunning={self._c.isProgramRunning()})"))
        self._dashboard = dashboard_client.DashboardClient(self.host)
        self._dashboard.connect()
        if self._dashboard.isConnected():
            self.controller_version = self._dashboard.polyscopeVersion()
        self._faulted = False
        self._stall_fault = None
        self._stuck_call = None
        self._last_t, self._last_t_wall = self._r.getTimestamp(), time.monotonic()
        # The receive stream's runtime_state lags the control script's start by a few samples
        # (more on a loaded machine): give it a bounded wait before judging health.
        deadline = time.monotonic() + 2.0 * self.stall_timeout_s
        while int(self._r.getRuntimeState()) != RUNTIME_PLAYING and time.monotonic() < deadline:
            time.sleep(0.01)
        self._check("connect")
        self._watchdog_set_hz = 0.0
        self._relax_watchdog()
        self._keepalive_stop.clear()
        self._keepalive = threading.Thread(target=self._keep_alive, name="ur-watchdog-kick",
                                           daemon=True)
        self._keepalive.start()

    def close(self) -> None:
        """End the control script (when the controller still answers) and disconnect."""
        self._stop_keepalive()
        if (self._c is not None and self._stuck_call is None and self._connected()
                and self._stream_fresh()):
            self._bounded("stopScript", self._c.stopScript)
        self._teardown()
        self.log.write("closed")

    def _stop_keepalive(self) -> None:
        self._keepalive_stop.set()
        if self._keepalive is not None:
            self._keepalive.join(2.0)
            self._keepalive = None

    def _teardown(self) -> None:
        self._stop_keepalive()
        if self._c is not None:
            self._bounded("disconnect", self._c.disconnect, timeout_s=5.0)
            self._c = None
        if self._dashboard is not None:
            if self._dashboard.isConnected():
                self._dashboard.disconnect()
            self._dashboard = None
        if self._r is not None:
            self._r.disconnect()
            self._r = None

    # -- reading ----------------------------------------------------------------------------
    def _connected(self) -> bool:
        return (self._r is not None and self._c is not None and self._r.isConnected()
                and self._c.isConnected())

    def _poll_stream(self) -> bool:
        """True when a new sample arrived since the last poll (its timestamp changed)."""
        t = self._r.getTimestamp()
        if t == self._last_t:
            return False
        self._last_t, self._last_t_wall = t, time.monotonic()
        return True

    def _stream_age(self) -> float:
        self._poll_stream()
        return time.monotonic() - self._last_t_wall

    def _stream_fresh(self) -> bool:
        return self._r is not None and self._stream_age() < 0.5 * self.stall_timeout_s

    def health(self) -> ArmHealth:
        if self._r is None:
            return ArmHealth(False, False, False, False, 0, "DISCONNECTED", 0, "UNKNOWN", 0,
                             self.controller_version, math.inf, self._faulted)
        bits = int(self._r.getSafetyStatusBits())
        robot_mode, safety_mode = int(self._r.getRobotMode()), int(self._r.getSafetyMode())
        return ArmHealth(
            connected=self._connected(),
            program_running=int(self._r.getRuntimeState()) == RUNTIME_PLAYING,
            protective_stop=bool(bits & BIT_PROTECTIVE),
            emergency_stop=bool(bits & BITS_EMERGENCY),
            robot_mode=robot_mode, robot_mode_name=ROBOT_MODE_NAMES.get(robot_mode, "UNKNOWN"),
            safety_mode=safety_mode,
            safety_mode_name=SAFETY_MODE_NAMES.get(safety_mode, "UNKNOWN"),
            safety_status_bits=bits, controller_version=self.controller_version,
            stream_age_s=self._stream_age(), faulted=self._faulted)

    def state(self) -> ArmState:
        """The latest sample; raises ConnectionLost or StreamStalled when it is not current."""
        self._require_connected()
        if not self._connected():
            raise ConnectionLost(f"the RTDE connection to {self.host} is down", self.health())
        if self._stream_age() > self.stall_timeout_s:
            raise StreamStalled(self._stall_message("state"), self.health())
        return self._read_state()

    def _read_state(self) -> ArmState:
        r = self._r
        # The getters read one variable each; retry when a new sample lands in between.
        for _ in range(3):
            t = r.getTimestamp()
            q, qd = np.array(r.getActualQ()), np.array(r.getActualQd())
            pose, wrench = np.array(r.getActualTCPPose()), np.array(r.getActualTCPForce())
            if r.getTimestamp() == t:
                break
        return ArmState(t_s=float(t), q_rad=q, qd_rad_s=qd, X_BT=kin.pose_to_matrix(pose),
                        tcp_pose=pose, wrench_N=wrench)

    @property
    def streaming(self) -> bool:
        return self._activity in _STREAMS

    def _require_connected(self) -> None:
        if self._r is None or self._c is None:
            raise ConnectionLost("the driver is not connected: call connect() first")

    # -- fault detection and stopping -------------------------------------------------------
    def _stall_message(self, where: str) -> str:
        return (f"RTDE stream stalled during {where}: the controller timestamp stayed at "
                f"{self._last_t:.3f} s for {time.monotonic() - self._last_t_wall:.2f} s "
                f"(limit {self.stall_timeout_s:g} s)")

    def _diagnose(self, where: str) -> RobotFault | None:
        """The fault the controller shows now, or None."""
        if not self._connected():
            return ConnectionLost(f"RTDE connection to {self.host} lost during {where} "
                                  f"(receive connected={self._r.isConnected()}, control "
                                  f"connected={self._c.isConnected()})")
        if self._stream_age() > self.stall_timeout_s:
            return StreamStalled(self._stall_message(where))
        bits, safety_mode, robot_mode, runtime_state = self._read_status()
        detail = (f"safety_mode {SAFETY_MODE_NAMES.get(safety_mode, safety_mode)}, "
                  f"safety_status_bits 0x{bits:x}")
        if bits & BITS_EMERGENCY:
            return EmergencyStop(f"emergency stop during {where} ({detail})")
        if bits & BIT_PROTECTIVE:
            return ProtectiveStop(f"protective stop during {where} ({detail}); inspect the "
                                  "cause, then unlock it on the pendant or dashboard")
        if bits & (BIT_SAFEGUARD | BITS_FAULT):
            return SafetyFault(f"safety stop during {where} ({detail})")
        if robot_mode != ROBOT_MODE_RUNNING:
            return RobotNotReady(f"robot mode is {ROBOT_MODE_NAMES.get(robot_mode, robot_mode)}"
                                 f" during {where}, not RUNNING (power on and release the brakes)")
        if runtime_state != RUNTIME_PLAYING:
            return ProgramNotRunning(f"ur_rtde's control script is not running during {where} "
                                     f"(runtime_state {runtime_state}; stopped "
                                     "by the watchdog, the pendant or a program error?)")
        if self._stuck_call is not None:
            return ConnectionLost(f"a previous controller call ({self._stuck_call}) never "
                                  "returned; reconnect")
        return None

    def _read_status(self) -> tuple[int, int, int, int]:
        """Safety status bits, safety mode, robot mode and runtime state. A safety stop pauses
        the script and raises the safety bits in the same controller cycle, but the getters read
        one variable each, so a read across two samples can show the pause without its cause:
        a stop with no cause is read again from the next sample before it is believed."""
        t, status = self._status_sample()
        bits, _, robot_mode, runtime_state = status
        stopped = robot_mode != ROBOT_MODE_RUNNING or runtime_state != RUNTIME_PLAYING
        if stopped and not bits & _BITS_STOP:
            deadline = time.monotonic() + self.stall_timeout_s
            while self._r.getTimestamp() == t and time.monotonic() < deadline:
                time.sleep(_POLL_S)
            t, status = self._status_sample()
        return status

    def _status_sample(self) -> tuple[float, tuple[int, int, int, int]]:
        r = self._r
        for _ in range(3):
            t = r.getTimestamp()
            status = (int(r.getSafetyStatusBits()), int(r.getSafetyMode()),
                      int(r.getRobotMode()), int(r.getRuntimeState()))
            if r.getTimestamp() == t:
                break
        return t, status

    def _check(self, where: str) -> None:
        """Raise (after a best-effort stop) if the controller shows a fault."""
        if self._stall_fault is not None:
            raise self._stall_fault
        if self._faulted:
            raise self._logged(CommandRejected(
                f"{where}: the driver is faulted after an earlier error; close() and connect() "
                "again once the cause is cleared"))
        fault = self._diagnose(where)
        if fault is not None:
            self._fault(fault)

    def _refused(self, where: str, fallback: RobotFault):
        """Fault on a refused command with the cause the controller shows. The refusal can come
        back before the receive stream's next sample shows why (a protective stop stops the
        script and raises the safety bits in the same controller cycle), so wait for a cause up
        to the stall timeout before blaming the command itself."""
        deadline = time.monotonic() + self.stall_timeout_s
        fault = self._diagnose(where)
        while fault is None and time.monotonic() < deadline:
            time.sleep(_POLL_S)
            fault = self._diagnose(where)
        self._fault(fault or fallback)

    def _fault(self, fault: RobotFault):
        """Stop kicking the watchdog, stop the arm as well as possible, then raise ``fault``."""
        self._stop_for(fault)
        raise fault

    def _stop_for(self, fault: RobotFault) -> None:
        with self._lock:
            self._faulted = True
        fault.health = self.health()
        self.log.write("fault", type=type(fault).__name__, message=str(fault),
                       activity=self._activity, health=fault.health.__dict__)
        self._best_effort_stop()

    def _logged(self, fault: RobotFault) -> RobotFault:
        self.log.write("fault", type=type(fault).__name__, message=str(fault))
        return fault

    def _best_effort_stop(self) -> bool:
        """Stop whatever moves, without ever blocking for long. A waiting stop command is only
        sent while the stream is fresh (otherwise ur_rtde would wait for an answer that cannot
        come); in a speed mode a zero speed, which does not wait, goes first."""
        activity, ok = self._activity, False
        if self._c is None or not self._connected():
            self.log.write("stop_attempt", command=None, activity=activity,
                           skipped="not connected; the controller watchdog stops the program")
            return False
        if activity == "speed":
            with self._lock:
                ok = self._send("speedL", [0.0] * 6, self.limits.stop_tcp_accel_m_s2, 0.0)
            self.log.write("stop_attempt", command="speedL(0)", activity=activity, result=ok)
        elif activity == "joint_speed":
            with self._lock:
                ok = self._send("speedJ", [0.0] * 6, self.limits.stop_joint_accel_rad_s2, 0.0)
            self.log.write("stop_attempt", command="speedJ(0)", activity=activity, result=ok)
        if self._stuck_call is not None or not self._stream_fresh():
            self.log.write("stop_attempt", command=None, activity=activity,
                           skipped="stream not fresh; the controller watchdog stops the program")
            return ok
        if activity == "speed":
            name, fn, a = "speedStop", self._c.speedStop, self.limits.stop_tcp_accel_m_s2
        elif activity == "joint_speed":
            name, fn, a = "speedStop", self._c.speedStop, self.limits.stop_joint_accel_rad_s2
        elif activity == "joint_servo":
            name, fn, a = "servoStop", self._c.servoStop, self.limits.stop_joint_accel_rad_s2
        elif activity == "joint":
            name, fn, a = "stopJ", self._c.stopJ, self.limits.stop_joint_accel_rad_s2
        else:
            name, fn, a = "stopL", self._c.stopL, self.limits.stop_tcp_accel_m_s2
        done, result = self._bounded(name, fn, a)
        # stopJ/stopL return None; speedStop a bool.
        ok = done and result is not False
        self.log.write("stop_attempt", command=name, activity=activity, result=ok)
        return ok

    def stop(self) -> bool:
        """Stop the arm now (best effort, never raises; ends ``speed_joints`` streaming); True
        if the stop was acknowledged."""
        if self._c is None:
            return False
        self.log.write("call", name="stop")
        try:
            stopped = self._best_effort_stop()
        finally:
            if self._activity in _STREAMS:
                self._activity = None
        if stopped and self._activity is None and self._connected():
            try:
                self._relax_watchdog()
            except RobotFault:
                return False
        return stopped

    def _end_streaming(self) -> None:
        """Before another operation: a ``speed_joints``/``servo_joints`` stream must come to rest
        first."""
        if self._activity in _STREAMS:
            if not self.stop():
                self._refused("ending speed_joints",
                              CommandRejected("speedStop after speed_joints was not "
                                              "acknowledged"))

    # -- calling ur_rtde --------------------------------------------------------------------
    def _send(self, name: str, *args) -> bool:
        """A command that does not wait for the controller (the caller holds ``_lock``): its
        result, False also when ur_rtde raises — it does, e.g. "Timeout connecting to UR
        dashboard server", when the connection drops under it — so the caller diagnoses why."""
        try:
            return bool(getattr(self._c, name)(*args))
        except RuntimeError as e:
            self.log.write("cmd", name=name, args=list(args), error=repr(e))
            return False

    def _bounded(self, name: str, fn, *args, timeout_s: float | None = None):
        """Run a ur_rtde call that waits for the controller in a helper thread; (finished,
        result). A call that does not return in time is left behind and marks the driver
        stuck. The wait holds no lock: a wait longer than half the watchdog period is bridged by
        the keep-alive's kicks."""
        timeout_s = self.command_timeout_s if timeout_s is None else timeout_s
        box = {}

        def run():
            try:
                box["result"] = fn(*args)
            except Exception as e:          # ur_rtde raises RuntimeError for lost state
                box["error"] = e

        worker = threading.Thread(target=run, name=f"ur-{name}", daemon=True)
        with self._command_lock:
            self._waiting_since = time.monotonic()
            try:
                worker.start()
                worker.join(timeout_s)
            finally:
                self._waiting_since = None
                self._last_wait_end = time.monotonic()
        if worker.is_alive():
            self._stuck_call = name
            self.log.write("cmd", name=name, args=list(args), result=None,
                           error=f"no return after {timeout_s:g} s")
            return False, None
        if "error" in box:
            self.log.write("cmd", name=name, args=list(args), error=repr(box["error"]))
            return True, False
        self.log.write("cmd", name=name, args=list(args), result=box["result"])
        return True, box["result"]

    def _command(self, name: str, fn, *args) -> None:
        """A waiting command that must succeed: a False or no answer becomes a fault."""
        done, result = self._bounded(name, fn, *args)
        if done and result is not False:
            return
        self._refused(name, CommandRejected(f"{name}{tuple(args)} returned False") if done else
                      ConnectionLost(f"{name} did not return within {self.command_timeout_s:g} s"))

    def _set_watchdog(self, hz: float) -> None:
        if self._watchdog_set_hz != hz:
            self._command("setWatchdog", self._c.setWatchdog, hz)
            self._watchdog_set_hz = hz

    def _tighten_watchdog(self) -> None:
        """Before the arm moves: the watchdog at ``watchdog_hz``."""
        self._set_watchdog(self.watchdog_hz)

    def _relax_watchdog(self) -> None:
        """The arm rests: the watchdog at ``idle_watchdog_hz`` (never after a fault)."""
        if not self._faulted:
            self._set_watchdog(self.idle_watchdog_hz)

    def _kick(self) -> None:
        if not self._faulted:
            with self._lock:
                self._c.kickWatchdog()

    def _keep_alive(self) -> None:
        """Kick the watchdog between operations, and during a waiting command that has lasted
        half the watchdog period (by then the script has read the command, so the kick's command
        0 cannot replace it). Not during the move and press loops, which kick themselves after
        each of their commands (a kick landing in the same controller cycle right after a speedL
        would replace that command before the script ever read it), and never while a joint
        stream is open: a stream is fed by its own targets, so a stalled caller starves the
        watchdog — and past ``stream_stall_limit_s`` this thread stops the arm."""
        bridge_s = 0.5 / self.watchdog_hz
        period = min(0.2 / self.watchdog_hz, STALL_POLL_FRACTION * self.stream_stall_limit_s)
        while not self._keepalive_stop.wait(period):
            if self._faulted or self._stuck_call is not None:
                continue
            waiting = self._waiting_since
            if waiting is not None:
                if time.monotonic() - waiting > bridge_s:
                    self._kick_quietly(lambda: self._waiting_since is not None)
                continue
            if self._activity == "joint_servo":
                self._watch_servo_stream()
            elif self._activity is None:
                self._kick_quietly(lambda: self._activity is None)

    def _kick_quietly(self, still) -> None:
        """Kick, if ``still()`` holds once the lock is held (an operation may have begun)."""
        with self._lock:
            if not still():
                return
            try:
                self._c.kickWatchdog()
            except (RuntimeError, AttributeError):
                pass

    def _watch_servo_stream(self) -> None:
        with self._lock:
            # Silence counts from the last target or the end of the last waiting command (a
            # servoStop that just returned is not a stalled caller).
            silent = time.monotonic() - max(self._last_servo_wall, self._last_wait_end)
            if (self._activity != "joint_servo" or self._faulted
                    or silent <= self.stream_stall_limit_s):
                return
            fault = CommandStreamStalled(
                f"no servo target for {silent:.2f} s (stream_stall_limit_s "
                f"{self.stream_stall_limit_s:g} s): the caller stalled, the arm was stopped")
            self._stall_fault = fault
            self._faulted = True
        self._stop_for(fault)

    def _next_sample(self, where: str) -> float:
        """Wait for the next RTDE sample (its controller time, s); faults if the stream stalls or
        the connection drops."""
        while True:
            if not self._connected():
                self._fault(ConnectionLost(f"RTDE connection to {self.host} lost during "
                                           f"{where}"))
            if self._poll_stream():
                return self._last_t
            if time.monotonic() - self._last_t_wall > self.stall_timeout_s:
                self._fault(StreamStalled(self._stall_message(where)))
            time.sleep(_POLL_S)

    # -- moves ------------------------------------------------------------------------------
    def move_joints(self, q_rad, speed_rad_s: float | None = None,
                    accel_rad_s2: float | None = None, timeout_s: float | None = None
                    ) -> MoveResult:
        """Move to joint angles q_rad (6,) in joint space (``moveJ``), the leading axis at
        speed_rad_s / accel_rad_s2 (clamped to the limits); returns when the arm is there."""
        q = np.asarray(q_rad, dtype=float).reshape(-1)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_rad must be 6 finite joint angles, got {q_rad!r}")
        if np.any(np.abs(q) > kin.JOINT_POSITION_LIMIT_RAD):
            raise ValueError("q_rad is outside the UR5's ±2π joint range")
        lim = self.limits
        v = _clamp(speed_rad_s, lim.joint_speed_rad_s, lim.joint_speed_rad_s, "speed_rad_s")
        a = _clamp(accel_rad_s2, lim.joint_accel_rad_s2, lim.joint_accel_rad_s2, "accel_rad_s2")
        self.log.write("call", name="move_joints", q_rad=q, speed_rad_s=v, accel_rad_s2=a)
        self._require_connected()
        self._end_streaming()
        self._check("move_joints")
        distance = float(np.max(np.abs(q - np.array(self._r.getActualQ()))))

        def error():
            return float(np.max(np.abs(np.array(self._r.getActualQ()) - q)))

        return self._move("joint", "moveJ", self._c.moveJ, q.tolist(), v, a,
                          _move_time(distance, v, a), timeout_s, error, lim.joint_tolerance_rad)

    def move_linear(self, pose, speed_m_s: float | None = None, accel_m_s2: float | None = None,
                    timeout_s: float | None = None) -> MoveResult:
        """Move the TCP in a straight line (``moveL``) to ``pose``: a 4×4 X_BT or UR's
        [x, y, z, rx, ry, rz] in B, at speed_m_s / accel_m_s2 (clamped to the limits)."""
        P = np.asarray(pose, dtype=float)
        target = kin.matrix_to_pose(P) if P.shape == (4, 4) else P.reshape(-1)
        if target.shape != (6,) or not np.all(np.isfinite(target)):
            raise ValueError(f"pose must be a 4×4 transform or 6 finite numbers, got {pose!r}")
        lim = self.limits
        v = _clamp(speed_m_s, lim.tcp_speed_m_s, lim.tcp_speed_m_s, "speed_m_s")
        a = _clamp(accel_m_s2, lim.tcp_accel_m_s2, lim.tcp_accel_m_s2, "accel_m_s2")
        self.log.write("call", name="move_linear", pose=target, speed_m_s=v, accel_m_s2=a)
        self._require_connected()
        self._end_streaming()
        self._check("move_linear")
        X_goal = kin.pose_to_matrix(target)
        X_now = kin.pose_to_matrix(self._r.getActualTCPPose())
        e0 = kin.pose_error(X_goal, X_now)
        distance = max(float(np.linalg.norm(e0[:3])), 0.1 * float(np.linalg.norm(e0[3:])))

        def error():
            e = kin.pose_error(X_goal, kin.pose_to_matrix(self._r.getActualTCPPose()))
            # Scaled so that the rotation tolerance weighs as much as the position tolerance.
            return max(float(np.linalg.norm(e[:3])),
                       float(np.linalg.norm(e[3:])) * lim.position_tolerance_m
                       / lim.rotation_tolerance_rad)

        return self._move("linear", "moveL", self._c.moveL, target.tolist(), v, a,
                          _move_time(distance, v, a), timeout_s, error, lim.position_tolerance_m)

    def _move(self, activity, name, fn, target, v, a, planned_s, timeout_s, error, tolerance):
        started = time.monotonic()
        self._tighten_watchdog()
        self._activity = activity
        try:
            self._command(name, fn, target, v, a, True)
            deadline = started + (timeout_s if timeout_s is not None else 2.0 * planned_s + 3.0)
            seen_running = False
            while True:
                self._next_sample(name)
                self._kick()
                self._check(name)
                running = self._c.getAsyncOperationProgress() >= 0
                seen_running |= running
                if not running and (seen_running or error() <= tolerance):
                    break
                if time.monotonic() > deadline:
                    self._fault(MotionIncomplete(
                        f"{name} did not finish within {deadline - started:.1f} s "
                        f"(error {error():.2e})"))
            remaining = error()
            if remaining > tolerance:
                self._fault(MotionIncomplete(f"{name} ended {remaining:.2e} from its target "
                                             f"(tolerance {tolerance:g})"))
        finally:
            self._activity = None
        self._relax_watchdog()
        s = self._read_state()
        result = MoveResult(q_rad=s.q_rad, X_BT=s.X_BT, error=remaining,
                            duration_s=time.monotonic() - started)
        self.log.write("result", name=name, error=remaining, duration_s=result.duration_s,
                       q_rad=s.q_rad, tcp_pose=s.tcp_pose)
        return result

    # -- streaming --------------------------------------------------------------------------
    def speed_joints(self, qd_rad_s, accel_rad_s2: float, time_s: float) -> None:
        """Stream a joint velocity (``speedJ``; rad/s, leading-axis acceleration rad/s², held for
        ``time_s`` s): call it every control period. The velocity is scaled down as a whole (its
        direction kept) to the joint speed limit. Each call feeds the watchdog; when the calls
        stop, the controller stops the program. ``stop()`` ends the stream. Does not wait for a
        sample; faults raise after a stop."""
        qd = np.asarray(qd_rad_s, dtype=float).reshape(-1)
        if qd.shape != (6,) or not np.all(np.isfinite(qd)):
            raise ValueError(f"qd_rad_s must be 6 finite joint speeds, got {qd_rad_s!r}")
        lim = self.limits
        peak = float(np.max(np.abs(qd)))
        if peak > lim.joint_speed_rad_s:
            qd = qd * (lim.joint_speed_rad_s / peak)
        a = _clamp(accel_rad_s2, lim.joint_accel_rad_s2, lim.joint_accel_rad_s2, "accel_rad_s2")
        t = float(time_s)
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"time_s must be ≥ 0, got {time_s!r}")
        self._require_connected()
        if self._activity != "joint_speed":
            self.log.write("call", name="speed_joints", qd_rad_s=qd, accel_rad_s2=a, time_s=t)
            self._check("speed_joints")
            self._tighten_watchdog()
            # The keep-alive pauses while streaming (its kicks could replace a speedJ unread).
            self._activity = "joint_speed"
        else:
            self._check("speed_joints")
        with self._lock:
            ok = self._send("speedJ", qd.tolist(), a, t)
        if not ok:
            self._refused("speed_joints",
                          CommandRejected(f"speedJ({qd.tolist()}, {a}, {t}) returned False"))

    def servo_joints(self, q_rad, time_s: float, lookahead_s: float = 0.1,
                     gain: float = 300.0) -> None:
        """Stream a joint target (``servoJ``; rad) to be reached in ``time_s`` s, with UR's
        ``lookahead_s`` (0.03–0.2 s) and ``gain`` (100–2000): call it every control period. A
        target farther from the previous one (the first: from the arm) than the joint speed limit
        covers in 2 × ``time_s`` is refused after a stop (``CommandRejected``).
        When the calls pause, the arm holds the last target; only the calls feed the watchdog,
        and after ``stream_stall_limit_s`` without one the driver stops the arm and the next call
        raises ``CommandStreamStalled``. ``stop()`` ends the stream (``servoStop``)."""
        q = np.asarray(q_rad, dtype=float).reshape(-1)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_rad must be 6 finite joint angles, got {q_rad!r}")
        t = float(time_s)
        if not (math.isfinite(t) and t > 0.0):
            raise ValueError(f"time_s must be > 0, got {time_s!r}")
        if not (0.03 <= lookahead_s <= 0.2 and 100.0 <= gain <= 2000.0):
            raise ValueError(f"lookahead_s must be in [0.03, 0.2] and gain in [100, 2000], got "
                             f"{lookahead_s}, {gain}")
        self._require_connected()
        if self._activity != "joint_servo":
            self.log.write("call", name="servo_joints", q_rad=q, time_s=t,
                           lookahead_s=lookahead_s, gain=gain)
        self._check("servo_joints")
        if self._activity != "joint_servo":
            # A waiting command on the control path, once per stream: the stream's own targets
            # feed the tight watchdog from the next period on.
            self._tighten_watchdog()
        # A stream's first target is measured from the arm, later ones from the last target
        # (a servo lags its targets by a period or two).
        previous = (self._last_servo_q if self._activity == "joint_servo"
                    else np.asarray(self._r.getActualQ()))
        step = float(np.max(np.abs(q - previous)))
        reach = self.limits.joint_speed_rad_s * 2.0 * t
        if step > reach:
            self._fault(CommandRejected(
                f"servo_joints: target {step:.4f} rad from the last, more than the "
                f"{reach:.4f} rad the joint speed limit covers in 2 × {t} s"))
        with self._lock:
            # The keep-alive may have stopped a stalled stream since the check above.
            refused = self._faulted
            if not refused:
                self._activity = "joint_servo"
                self._last_servo_q = q
                ok = self._send("servoJ", q.tolist(), 0.0, 0.0, t, lookahead_s, gain)
                self._last_servo_wall = time.monotonic()
        if refused:
            self._check("servo_joints")
        if not ok:
            self._refused("servo_joints",
                          CommandRejected(f"servoJ({q.tolist()}, t={t}) returned False"))

    # -- the guarded press ------------------------------------------------------------------
    def guarded_press(self, direction, speed_m_s: float, threshold_N: float, force_cap_N: float,
                      travel_limit_m: float, timeout_s: float, tare: bool = True,
                      filter_samples: int = 3, tare_s: float = 0.1) -> PressResult:
        """Move the TCP along ``direction`` (3,, in B; normalised) at ``speed_m_s`` (``speedL``,
        client-side) until the press force — the tared force along −direction, averaged over
        ``filter_samples`` samples — reaches ``threshold_N`` (reason ``contact``), the unfiltered
        tared force magnitude reaches ``force_cap_N`` (``force_cap``), the TCP has gone
        ``travel_limit_m`` (``travel_limit``) or ``timeout_s`` has passed (``timeout``); then
        stop. ``tare``: at standstill, zero the e-Series sensor and average the force over
        ``tare_s`` first. Faults raise; the four endings do not."""
        u = np.asarray(direction, dtype=float).reshape(-1)
        if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-9:
            raise ValueError(f"direction must be a non-zero 3-vector, got {direction!r}")
        u = u / np.linalg.norm(u)
        lim = self.limits
        speed = _clamp(speed_m_s, speed_m_s, lim.press_speed_max_m_s, "speed_m_s")
        cap = _clamp(force_cap_N, force_cap_N, lim.force_cap_max_N, "force_cap_N")
        travel = _clamp(travel_limit_m, travel_limit_m, lim.press_travel_max_m, "travel_limit_m")
        threshold = _clamp(threshold_N, threshold_N, cap, "threshold_N")
        timeout = _clamp(timeout_s, timeout_s, math.inf, "timeout_s")
        if threshold >= cap:
            raise ValueError(f"threshold_N ({threshold_N}) must be below force_cap_N ({cap})")
        if int(filter_samples) < 1:
            raise ValueError("filter_samples must be at least 1")
        self.log.write("call", name="guarded_press", direction=u, speed_m_s=speed,
                       threshold_N=threshold, force_cap_N=cap, travel_limit_m=travel,
                       timeout_s=timeout, tare=tare, filter_samples=filter_samples)
        self._require_connected()
        self._end_streaming()
        self._check("guarded_press")
        self._tighten_watchdog()
        self._activity = "speed"
        try:
            result = self._press(u, speed, threshold, cap, travel, timeout, tare,
                                 int(filter_samples), tare_s)
        finally:
            self._activity = None
        self._relax_watchdog()
        return result

    def _wait_standstill(self, where: str, timeout_s: float = 2.0) -> None:
        deadline = time.monotonic() + timeout_s
        still = 0
        while still < 3:
            self._next_sample(where)
            self._kick()
            still = still + 1 if np.max(np.abs(self._r.getActualQd())) < 1e-3 else 0
            if time.monotonic() > deadline:
                self._fault(CommandRejected(f"{where}: the arm is not at standstill"))

    def _tare(self, tare_s: float) -> np.ndarray:
        self._wait_standstill("guarded_press tare")
        if self.controller == "e-series":
            self._command("zeroFtSensor", self._c.zeroFtSensor)
        n = max(5, int(round(tare_s * (self.frequency_hz or (500.0 if self.controller ==
                                                               "e-series" else 125.0)))))
        forces = []
        while len(forces) < n:
            self._next_sample("guarded_press tare")
            self._kick()
            forces.append(self._r.getActualTCPForce()[:3])
        return np.mean(forces, axis=0)

    def _press(self, u, speed, threshold, cap, travel_limit, timeout, tare, filter_samples,
               tare_s) -> PressResult:
        tare_N = self._tare(tare_s) if tare else np.zeros(3)
        self._check("guarded_press")
        start = self._read_state()
        p0 = start.X_BT[:3, 3]
        window = deque(maxlen=filter_samples)
        peak, samples = 0.0, 0
        twist = np.concatenate([u * speed, np.zeros(3)]).tolist()
        with self._lock:
            ok = self._send("speedL", twist, self.limits.press_accel_m_s2, 0.0)
        self.log.write("cmd", name="speedL", args=[twist, self.limits.press_accel_m_s2, 0.0],
                       result=ok)
        if not ok:
            self._refused("guarded_press speedL", CommandRejected("speedL returned False"))
        started = time.monotonic()
        while True:
            self._next_sample("guarded_press")
            self._kick()
            # Sent after the kick, so the command register ends each cycle holding the speed
            # command (the kick's command 0 alone would not stop it, but must not replace the
            # first speedL before the script has read it).
            with self._lock:
                self._send("speedL", twist, self.limits.press_accel_m_s2, 0.0)
            self._check("guarded_press")
            s = self._read_state()
            samples += 1
            force = s.wrench_N[:3] - tare_N
            window.append(-float(force @ u))
            press_force = sum(window) / len(window)
            magnitude = float(np.linalg.norm(force))
            peak = max(peak, magnitude)
            moved = float((s.X_BT[:3, 3] - p0) @ u)
            if magnitude >= cap:
                reason = FORCE_CAP
            elif len(window) == filter_samples and press_force >= threshold:
                reason = CONTACT
            elif moved >= travel_limit:
                reason = TRAVEL_LIMIT
            elif time.monotonic() - started >= timeout:
                reason = TIMEOUT
            else:
                continue
            break
        stopped = self._best_effort_stop()
        if not stopped:
            self._refused("guarded_press stop",
                          CommandRejected("speedStop after the press was not acknowledged"))
        self._wait_standstill("guarded_press stop")
        final = self._read_state()
        result = PressResult(
            reason=reason, press_force_N=press_force, peak_force_N=peak, travel_m=moved,
            X_BT_latch=s.X_BT, X_BT_final=final.X_BT, q_latch_rad=s.q_rad,
            q_final_rad=final.q_rad, t_latch_s=s.t_s, duration_s=time.monotonic() - started,
            samples=samples, tare_N=tare_N, direction=u)
        self.log.write("result", name="guarded_press", reason=reason, press_force_N=press_force,
                       peak_force_N=peak, travel_m=moved, t_latch_s=s.t_s,
                       tcp_pose_latch=s.tcp_pose, tcp_pose_final=final.tcp_pose,
                       samples=samples, tare_N=tare_N)
        return result


def _move_time(distance: float, v: float, a: float) -> float:
    """Duration (s) of a rest-to-rest trapezoidal move over distance at speed v, acceleration a."""
    if distance <= 0.0:
        return 0.0
    if v * v / a > distance:
        return 2.0 * math.sqrt(distance / a)
    return distance / v + v / a
