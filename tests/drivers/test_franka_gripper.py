"""The Franka Hand's port (``drivers/franka/gripper.py``) and its process, against a stand-in for
pylibfranka's ``Gripper`` (its API: ``read_once().width``, ``move``, ``grasp``; a grasp whose fingers
settle outside width ± ε raises, as libfranka does on the hand's ``kFail``). franky-sim covers the real
protocol in ``test_franka_sim.py``; this covers what franky-sim cannot be made to do on cue."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from forceskills.drivers.franka.gripper import FrankaGripper, GripperConfig
from forceskills.hal import LinkFailure

HAND = '''
import os, time

class _State:
    def __init__(self, width):
        self.width = width

class Gripper:
    def __init__(self, host):
        self.width = 0.08

    def read_once(self):
        return _State(self.width)

    def move(self, width, speed):
        time.sleep(float(os.environ["HAND_MOVE_S"]))
        self.width = width
        return True

    def grasp(self, width, speed, force, eps_in, eps_out):
        time.sleep(float(os.environ["HAND_MOVE_S"]))
        self.width = 0.0
        if os.environ["HAND_GRASP"] == "fail":
            raise RuntimeError("libfranka gripper: command failed!")
        return os.environ["HAND_GRASP"] == "ok"
'''


@pytest.fixture
def hand(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A FrankaGripper whose process drives the stand-in; ``configure(grasp, move_s)`` before starting."""
    (tmp_path / "standin_hand.py").write_text(HAND)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    made: list[FrankaGripper] = []

    def start(grasp: str = "ok", move_s: float = 0.05, motion_timeout_s: float | None = None) -> FrankaGripper:
        monkeypatch.setenv("HAND_GRASP", grasp)
        monkeypatch.setenv("HAND_MOVE_S", str(move_s))
        g = FrankaGripper("127.0.0.1", GripperConfig(backend="standin_hand", connect_timeout_s=20.0,
                                                     motion_timeout_s=motion_timeout_s))
        made.append(g)
        return g

    yield start
    for g in made:
        g.close()
        assert g._proc.poll() is not None  # the hand's process is gone


def _wait(g: FrankaGripper, limit_s: float = 5.0) -> list[float]:
    """Poll as a program does; the times (s since the first poll) at which it read busy."""
    t0, busy = time.monotonic(), []
    while g.gripper_busy("follower"):
        busy.append(time.monotonic() - t0)
        assert busy[-1] < limit_s
        time.sleep(0.005)
    return busy


def test_a_grasp_libfranka_reports_failed_is_a_link_failure(hand) -> None:
    g = hand(grasp="fail")
    g.set_gripper("follower", True)
    with pytest.raises(LinkFailure, match=r"Franka Hand at 127\.0\.0\.1: grasp: RuntimeError: libfranka gripper"):
        _wait(g)
    assert "error" in g.last and not g.gripper_busy("follower")


def test_a_grasp_the_hand_reports_unsuccessful_is_a_link_failure(hand) -> None:
    g = hand(grasp="unsuccessful")
    g.set_gripper("follower", True)
    with pytest.raises(LinkFailure, match=r"grasp: the hand reports it failed \(width 0\.0 mm\)"):
        _wait(g)


def test_a_second_command_is_busy_until_its_own_motion_ends(hand) -> None:
    """Close, then open while the close still runs: the close's reply must not end the open. Before,
    the first reply read as the end of both, 0.3 s before the hand had opened."""
    g = hand(move_s=0.3)
    g.set_gripper("follower", True)
    g.set_gripper("follower", False)
    busy = _wait(g)
    assert busy[-1] > 0.45  # both motions, one after the other (0.6 s)
    assert g.last.get("ok") is True and g.width == pytest.approx(0.08)


def test_an_earlier_command_that_failed_does_not_fail_the_one_that_replaced_it(hand) -> None:
    g = hand(grasp="fail", move_s=0.1)
    g.set_gripper("follower", True)
    g.set_gripper("follower", False)  # the program moved on: the grasp's failure is not its outcome
    _wait(g)
    assert g.last.get("ok") is True


def test_a_hand_process_that_ends_is_a_link_failure_on_the_next_poll_and_command(hand) -> None:
    g = hand(move_s=1.0)
    g.set_gripper("follower", False)
    g._proc.kill()
    g._proc.wait(5.0)
    with pytest.raises(LinkFailure, match="the gripper process ended"):
        _wait(g)
    with pytest.raises(LinkFailure, match="the gripper process ended"):
        g.set_gripper("follower", True)


def test_a_frozen_hand_process_is_a_link_failure_after_the_motion_timeout(hand) -> None:
    """A stopped process (SIGSTOP) never sends EOF: the hand read busy for ever and only a program's own
    timeout ended the wait, as `timeout`, not `gripper`."""
    import signal

    g = hand(move_s=0.05, motion_timeout_s=1.0)
    os.kill(g._proc.pid, signal.SIGSTOP)
    try:
        g.set_gripper("follower", True)
        t0 = time.monotonic()
        with pytest.raises(LinkFailure, match=r"grasp: not done within 1 s \(the hand's process does not answer\)"):
            _wait(g)
        assert 1.0 <= time.monotonic() - t0 < 3.0
        assert not g.gripper_busy("follower")
    finally:
        os.kill(g._proc.pid, signal.SIGCONT)


def test_a_command_queued_behind_a_motion_gets_its_own_time(hand) -> None:
    g = hand(move_s=0.6, motion_timeout_s=1.0)
    g.set_gripper("follower", True)
    g.set_gripper("follower", False)  # 1.2 s of motion in all: within 2 x 1 s
    _wait(g)
    assert g.last.get("ok") is True
