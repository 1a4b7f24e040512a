"""The loopback UR controller emulator: its pieces offline, then contract tests with the real
ur_rtde client against it (CB3 and e-Series). Emulator tests bind the fixed UR ports and run
serialised: one module-scoped emulator at a time (``hw_ur5_rtde.emulator.pytest_plugin``)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from hw_ur5_rtde import kinematics as kin
from hw_ur5_rtde.emulator import launch, parse_fault
from hw_ur5_rtde.emulator import rtde_protocol as rp
from hw_ur5_rtde.emulator.arm import Trapezoid
from hw_ur5_rtde.emulator.config import DEFAULT_INITIAL_Q
from hw_ur5_rtde.emulator.control_script import complete_program, read_script

pytest_plugins = ["hw_ur5_rtde.emulator.pytest_plugin"]

Q0 = np.array(DEFAULT_INITIAL_Q)
Z_TCP0 = float(kin.forward_kinematics(Q0)[2, 3])


# -- offline ----------------------------------------------------------------------------------
def test_fault_specs_parse_and_round_trip():
    f = parse_fault("spike@speedl+0.3:force=60,duration=0.08")
    assert (f.kind, f.event, f.delay_s) == ("spike", "speedl", 0.3)
    assert f.params == {"force": 60.0, "duration": 0.08}
    assert parse_fault(f.spec()) == f
    assert parse_fault("drop@12.5").event == "start"
    assert math.isinf(parse_fault("drop@1").duration_s)
    assert parse_fault("stall@script+1").duration_s == 1.5
    for bad in ("melt@1", "pstop", "pstop@soon", "pstop@later+1", "spike@1:colour=red",
                "pstop@-1"):
        with pytest.raises(ValueError):
            parse_fault(bad)


def test_kinematics_jacobian_and_inverse():
    q = Q0 + np.array([0.3, -0.2, 0.25, 0.1, -0.3, 0.4])
    X = kin.forward_kinematics(q)
    J = kin.jacobian(q)
    eps = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        numeric = kin.pose_error(kin.forward_kinematics(q + dq), X) / eps
        np.testing.assert_allclose(J[:, i], numeric, atol=1e-5)
    q_ik, ok = kin.inverse_kinematics(X, q + 0.05)
    assert ok and np.max(np.abs(q_ik - q)) < 1e-8
    pose = kin.matrix_to_pose(X)
    np.testing.assert_allclose(kin.pose_to_matrix(pose), X, atol=1e-12)
    # The start pose points the tool straight down (a rotation of π: the axis branch).
    R_down = kin.forward_kinematics(Q0)[:3, :3]
    np.testing.assert_allclose(kin.rotation_from_rotvec(kin.rotvec_from_rotation(R_down)),
                               R_down, atol=1e-9)


def test_trapezoid_reaches_one_at_its_duration():
    for length, v, a in ((1.0, 0.5, 1.0), (0.01, 1.0, 1.0), (0.0, 1.0, 1.0)):
        p = Trapezoid(length, v, a)
        assert p(p.duration_s) == (1.0, 0.0)
        s_mid, sd_mid = p(p.duration_s / 2)
        assert 0.0 <= s_mid <= 1.0 and sd_mid * max(length, 1e-12) <= v + 1e-12


def test_control_script_facts_and_framing():
    # ur_rtde injects the register offset after the marker's newline (seen in 1.6.5's upload).
    header = ("def rtde_control():\n    global reg_offset_float = # float register offset\n"
              "24    global reg_offset_int = # int register offset\n24    global x = 2\n")
    body = ('    rtde_set_watchdog("input_int_register_24", watchdog_min_frequency, "pause")\n'
            "    step_back = tool_contact(direction=contact_dir)\nend\n")
    facts = read_script(header + body)
    assert facts.register_offset == 24 and facts.watchdog_action == "pause"
    assert facts.has_tool_contact and facts.is_rtde_control
    assert complete_program(header) is None
    assert complete_program("noise\n" + header + body + "def next") == header + body


def test_the_command_line_refuses_a_bad_fault_before_binding():
    done = subprocess.run([sys.executable, "-m", "hw_ur5_rtde.emulator", "--fault", "melt@1"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "kind must be one of" in done.stderr
    assert "UR_EMULATOR_READY" not in done.stdout


def test_rtde_package_helpers():
    buf = bytearray(rp.pack(ord("V"), b"\x00\x02") + rp.pack(ord("S")) + b"\x00")
    assert rp.split_packages(buf) == [(ord("V"), b"\x00\x02"), (ord("S"), b"")]
    assert buf == bytearray(b"\x00")
    assert rp.names_from_payload(b"timestamp,actual_q,") == ["timestamp", "actual_q"]
    st = rp.recipe_struct(["INT32", "VECTOR6D", "UINT32"])
    assert st.size == 4 + 48 + 4
    assert rp.value_counts(["INT32", "VECTOR6D", "VECTOR3D"]) == [1, 6, 3]


# -- against the real ur_rtde client -------------------------------------------------------------
Z_PLATE = Z_TCP0 - 0.004
HOST = "127.0.0.1"


EMULATORS = {
    "cb3": {"controller": "cb3"},
    "e-series": {"controller": "e-series"},
    "short-lived": {"controller": "cb3", "lifetime_s": 2.0},
    "sigterm": {"controller": "cb3"},
}


@pytest.fixture(scope="module", params=["cb3", "e-series"])
def emulator(request, tmp_path_factory):
    kw = {"lifetime_s": 60.0, **EMULATORS[request.param]}
    with launch(z_plate_m=Z_PLATE, workdir=tmp_path_factory.mktemp(f"emu_{request.param}"),
                **kw) as emu:
        yield emu


@pytest.fixture(scope="module")
def ur(emulator):
    """The real client's receive and control interfaces, connected to the emulator."""
    rtde_receive = pytest.importorskip("rtde_receive")
    rtde_control = pytest.importorskip("rtde_control")
    r = rtde_receive.RTDEReceiveInterface(HOST)
    c = rtde_control.RTDEControlInterface(HOST)
    yield r, c
    c.stopScript()
    c.disconnect()
    r.disconnect()


def _wait(predicate, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_receive_interface_connects_and_streams(emulator, ur):
    r, _ = ur
    assert r.isConnected()
    np.testing.assert_allclose(r.getActualQ(), Q0, atol=1e-12)
    np.testing.assert_allclose(r.getActualTCPPose()[:3], kin.forward_kinematics(Q0)[:3, 3],
                               atol=1e-9)
    assert r.getRobotMode() == 7 and r.getSafetyMode() == 1 and r.getSafetyStatusBits() == 1
    t0 = r.getTimestamp()
    assert _wait(lambda: r.getTimestamp() >= t0 + 0.2, 10.0)
    period = 1.0 / emulator.config.profile.frequency_hz
    t1 = r.getTimestamp()
    assert _wait(lambda: r.getTimestamp() != t1)
    # Consecutive samples are one controller period apart (or a few, on a busy host).
    step = r.getTimestamp() - t1
    assert step == pytest.approx(round(step / period) * period, abs=1e-9)


def test_dashboard_answers_like_the_controller(emulator, ur):
    dashboard_client = pytest.importorskip("dashboard_client")
    d = dashboard_client.DashboardClient(HOST)
    d.connect()
    try:
        major, minor, bugfix, build = emulator.config.profile.version
        assert d.polyscopeVersion() == f"{major}.{minor}.{bugfix}.{build}"
        assert d.robotmode() == "Robotmode: RUNNING"
        assert d.safetymode() == "Safetymode: NORMAL"
        assert d.running()
        assert d.programState().startswith("PLAYING")
        if major >= 5:
            assert d.safetystatus() == "Safetystatus: NORMAL"
            assert d.isInRemoteControl()
    finally:
        d.disconnect()


def test_control_script_uploaded_and_running(emulator, ur):
    _, c = ur
    assert c.isConnected() and c.isProgramRunning()
    uploads = emulator.events("script_received")
    assert uploads and uploads[-1]["is_rtde_control"]
    # The controller-version filter keeps move_until_contact's tool_contact only from 5.4 on.
    assert uploads[-1]["has_tool_contact"] == (emulator.config.controller == "e-series")


def test_move_j_arrives_within_a_milliradian(ur):
    r, c = ur
    # Up and away from the plate all the way (it lies 4 mm under the start pose).
    q = Q0 + np.array([0.15, -0.15, 0.1, 0.05, -0.08, 0.2])
    assert c.moveJ(q.tolist(), 1.0, 2.0)
    # The receive stream's latest sample can be the cycle before the stop under load: wait for
    # the next one rather than read a stale speed.
    assert _wait(lambda: np.max(np.abs(r.getActualQd())) == 0.0, 1.0)
    assert np.max(np.abs(np.array(r.getActualQ()) - q)) < 1e-3
    assert c.moveJ(Q0.tolist(), 1.0, 2.0)


def test_async_move_reports_progress(ur):
    r, c = ur
    q = Q0.copy()
    q[0] += 0.2
    assert c.moveJ(q.tolist(), 0.5, 1.0, True)
    assert c.getAsyncOperationProgress() >= 0
    assert _wait(lambda: c.getAsyncOperationProgress() < 0, 10.0)
    assert np.max(np.abs(np.array(r.getActualQ()) - q)) < 1e-3
    assert c.moveJ(Q0.tolist(), 1.0, 2.0)


def test_move_l_follows_a_straight_line(ur):
    r, c = ur
    start = np.array(r.getActualTCPPose())
    goal = start + np.array([0.03, -0.02, 0.01, 0.0, 0.0, 0.0])
    assert c.moveL(goal.tolist(), 0.1, 1.0, True)
    worst = 0.0
    while c.getAsyncOperationProgress() >= 0:
        p = np.array(r.getActualTCPPose()[:3])
        d = goal[:3] - start[:3]
        off_line = np.linalg.norm(np.cross(p - start[:3], d)) / np.linalg.norm(d)
        worst = max(worst, off_line)
        time.sleep(0.005)
    assert worst < 1e-6
    # The receive stream's latest sample can be the cycle before the end under load (as after
    # moveJ above): wait for the one at rest rather than read a stale pose.
    assert _wait(lambda: np.max(np.abs(r.getActualQd())) == 0.0, 1.0)
    np.testing.assert_allclose(r.getActualTCPPose(), goal, atol=1e-6)
    assert c.moveJ(Q0.tolist(), 1.0, 2.0)


def test_inverse_and_forward_kinematics(ur):
    r, c = ur
    # Only the no-argument forward kinematics: ur_rtde 1.6.5's script reads the TCP offset of
    # getForwardKinematics(q) from input registers 6–11, which that call does not write (stale
    # values), and getForwardKinematics(q, tcp_offset) sends 12 values on the 7-variable recipe,
    # which the controller drops — the call then waits for an answer for up to 300 s.
    np.testing.assert_allclose(c.getForwardKinematics(), r.getActualTCPPose(), atol=1e-9)
    q = Q0 + np.array([0.1, 0.1, -0.1, 0.05, 0.05, 0.05])
    pose = kin.matrix_to_pose(kin.forward_kinematics(q))
    np.testing.assert_allclose(c.getInverseKinematics(pose.tolist(), Q0.tolist()), q, atol=1e-6)


def test_speed_l_and_the_plate_force(emulator, ur):
    r, c = ur
    assert c.speedL([0.0, 0.0, -0.01, 0.0, 0.0, 0.0], 0.5, 0.0)
    # From 4 mm above the plate at 10 mm/s: about 1 mm into it after 0.5 s.
    assert _wait(lambda: r.getActualTCPPose()[2] < Z_PLATE - 0.001, 10.0)
    assert c.speedStop(1.0)
    z = r.getActualTCPPose()[2]
    expected = emulator.config.plate_stiffness_N_per_m * (Z_PLATE - z)
    forces = []
    t = r.getTimestamp()
    while len(forces) < 40:
        if r.getTimestamp() != t:
            t = r.getTimestamp()
            forces.append(r.getActualTCPForce()[2])
        time.sleep(0.001)
    sigma = emulator.config.profile.force_noise_N
    bias = emulator.config.profile.force_bias_N[2]
    assert np.mean(forces) == pytest.approx(expected + bias, abs=4 * sigma / math.sqrt(40) + 0.2)
    assert c.moveJ(Q0.tolist(), 1.0, 2.0)


def test_zero_ft_sensor_removes_the_offset(emulator, ur):
    r, c = ur
    assert c.zeroFtSensor()
    t, forces = r.getTimestamp(), []
    while len(forces) < 40:
        if r.getTimestamp() != t:
            t = r.getTimestamp()
            forces.append(r.getActualTCPForce()[:3])
        time.sleep(0.001)
    sigma = emulator.config.profile.force_noise_N
    np.testing.assert_allclose(np.mean(forces, axis=0), 0.0, atol=4 * sigma / math.sqrt(40))


def test_move_until_contact_needs_polyscope_5_4(emulator, ur):
    r, c = ur
    started = time.monotonic()
    assert c.moveUntilContact([0.0, 0.0, -0.02, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0, 0.0, 0.0],
                              0.5)
    z = r.getActualTCPPose()[2]
    if emulator.config.controller == "cb3":
        # Stripped from the CB3 script: done at once, nothing moved.
        assert time.monotonic() - started < 1.0
        assert z == pytest.approx(Z_TCP0, abs=1e-9)
    else:
        # Stopped on contact and went back to where the contact began: at the plate.
        assert z == pytest.approx(Z_PLATE, abs=1e-3)
        assert c.moveJ(Q0.tolist(), 1.0, 2.0)


def test_watchdog_stops_the_program_without_kicks(emulator, ur):
    _, c = ur
    assert c.setWatchdog(4.0)
    for _ in range(20):
        assert c.kickWatchdog()
        time.sleep(0.02)
    assert c.isProgramRunning()
    assert _wait(lambda: not c.isProgramRunning(), 5.0)
    assert emulator.events("watchdog_timeout")
    # The next command finds no program: ur_rtde answers False.
    assert not c.moveJ(Q0.tolist(), 1.0, 2.0)
    assert c.reuploadScript()
    assert _wait(c.isProgramRunning, 10.0)


@pytest.mark.parametrize("emulator", ["short-lived"], indirect=True)
def test_the_lifetime_ends_the_process_cleanly(emulator):
    assert emulator.process.wait(timeout=30) == 0
    names = [e["event"] for e in emulator.events()]
    assert "lifetime_over" in names and names[-1] == "shutdown"
    assert "UR_EMULATOR_EXIT" in emulator.output()


@pytest.mark.parametrize("emulator", ["sigterm"], indirect=True)
def test_sigterm_shuts_down_cleanly(emulator):
    assert emulator.stop() == 0
    names = [e["event"] for e in emulator.events()]
    assert "lifetime_over" not in names and names[-1] == "shutdown"


def _alive(pid: int) -> bool:
    """Whether the process runs (a zombie waiting to be reaped has ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_an_emulator_ends_with_the_process_that_launched_it(tmp_path):
    """Its launcher killed outright (no clean-up runs): the emulator notices and exits, freeing
    the controller's ports for the next run."""
    script = ("import time\nfrom hw_ur5_rtde.emulator import launch\n"
              f"emu = launch(workdir={str(tmp_path)!r}, lifetime_s=300)\nemu.start()\n"
              "print(emu.process.pid, flush=True)\ntime.sleep(300)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    pid = int(parent.stdout.readline())
    assert _alive(pid)
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 10.0
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid)
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert events[-2]["event"] == "parent_gone" and events[-1]["event"] == "shutdown"
