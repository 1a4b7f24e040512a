"""``drake-crack robot-check`` against the loopback emulator, and its refusals."""

from pathlib import Path

from drake_crack.cli import main
from hw_ur5_rtde.emulator import launch

SCENARIO = str(Path(__file__).resolve().parents[1] / "diagrams" / "hardware_emulated.yaml")


def test_robot_check_prints_the_controller_and_exits_zero(capsys):
    with launch(controller="e-series", lifetime_s=60.0):
        code = main(["robot-check", "--host", "127.0.0.1", "--scenario", SCENARIO])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "controller version  5.11" in out and "RUNNING" in out and "NORMAL" in out
    assert "joints q (rad)" in out and "wrench" in out


def test_robot_check_refuses_a_host_outside_the_allow_list(capsys):
    assert main(["robot-check", "--host", "10.1.2.3", "--scenario", SCENARIO]) == 1
    assert "HostNotAllowed" in capsys.readouterr().err


def test_robot_check_fails_clearly_when_nothing_listens(capsys):
    assert main(["robot-check", "--host", "127.0.0.1", "--scenario", SCENARIO]) == 1
    assert "ConnectionLost" in capsys.readouterr().err
