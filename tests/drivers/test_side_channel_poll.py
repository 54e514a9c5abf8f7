"""The side channel's gripper poll never stalls a control cycle: a local UDP server on 127.0.0.1 that
answers at once, late, never, or with a refusal. No timing is asserted: what a poll returns is."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from typing import Iterator

import pytest

from forceskills.drivers.abb_egm.side_channel import SideChannelClient, SideChannelError
from forceskills.hal import LinkFailure


@contextlib.contextmanager
def _server(mode: str, delay_s: float = 0.0) -> Iterator[tuple[int, list[dict]]]:
    """Answers gripper_busy with busy = False: at once, after ``delay_s``, never ("drop") or with an error."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.02)
    seen: list[dict] = []
    stop = threading.Event()
    timers: list[threading.Timer] = []

    def serve() -> None:
        while not stop.is_set():
            try:
                data, addr = sock.recvfrom(8192)
            except (TimeoutError, OSError):
                continue
            req = json.loads(data)
            seen.append(req)
            rep = {"id": req["id"], "ok": True}
            if req["op"] == "gripper_busy":
                rep = {"id": req["id"], "ok": True, "busy": False} if mode != "refuse" else \
                    {"id": req["id"], "ok": False, "error": "no gripper 'middle'"}
            out = json.dumps(rep).encode()
            if mode == "drop" and req["op"] == "gripper_busy":
                continue
            if mode == "delay" and req["op"] == "gripper_busy":
                t = threading.Timer(delay_s, sock.sendto, (out, addr))
                timers.append(t)
                t.start()
            else:
                sock.sendto(out, addr)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        yield sock.getsockname()[1], seen
    finally:
        stop.set()
        for t in timers:
            t.cancel()
        th.join(timeout=2.0)
        sock.close()


def _client(port: int, timeout_s: float = 0.2) -> SideChannelClient:
    return SideChannelClient("127.0.0.1", port, timeout_s=timeout_s, retries=3, poll_wait_s=0.02)


def _poll_until_done(c: SideChannelClient, name: str, limit_s: float = 0.9) -> bool:
    """Poll as a program would, until the gripper is reported done (False if not within ``limit_s``)."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        if not c.gripper_busy(name):
            return True
        time.sleep(0.01)
    return False


def test_a_prompt_reply_is_this_cycles_answer() -> None:
    with _server("now") as (port, seen):
        c = _client(port)
        try:
            c.set_gripper("left", True)
            assert c.gripper_busy("left") is False
            assert c.gripper_busy("left") is False
        finally:
            c.close()
    assert [r["op"] for r in seen] == ["set_gripper", "gripper_busy", "gripper_busy"] and c.polls_late == 0


def test_a_late_reply_leaves_the_cycle_with_the_last_known_state_and_is_taken_on_a_later_poll() -> None:
    with _server("delay", delay_s=0.1) as (port, seen):
        c = _client(port, timeout_s=1.0)
        try:
            c.set_gripper("left", True)
            assert c.gripper_busy("left") is True  # no answer within the poll's wait: still moving
            assert c.polls_late == 1
            assert _poll_until_done(c, "left")
        finally:
            c.close()
    assert [r["op"] for r in seen].count("gripper_busy") == 1  # the later polls read the first one's answer


def test_a_poll_nobody_answers_is_resent_and_then_a_link_failure() -> None:
    with _server("drop") as (port, seen):
        c = _client(port)
        try:
            c.set_gripper("left", True)
            answers = []
            with pytest.raises(LinkFailure, match="no reply to gripper_busy after 3 tries"):
                for _ in range(200):  # 200 polls of 20 ms at most: bounded
                    answers.append(c.gripper_busy("left"))
        finally:
            c.close()
    assert answers and all(answers)  # busy until the failure: the program never sees a gripper done
    polls = [r for r in seen if r["op"] == "gripper_busy"]
    assert len(polls) >= 2 and len({r["id"] for r in polls}) == 1  # the same request re-sent


def test_a_refused_poll_is_a_side_channel_error() -> None:
    with _server("refuse") as (port, _seen):
        c = _client(port)
        try:
            with pytest.raises(SideChannelError, match="no gripper 'middle'"):
                c.gripper_busy("middle")
        finally:
            c.close()


def test_a_new_command_forgets_the_answer_to_the_poll_before_it() -> None:
    """An answer about the previous motion that comes after a new command does not end the new one."""
    with _server("delay", delay_s=0.05) as (port, _seen):
        c = _client(port, timeout_s=1.0)
        try:
            c.set_gripper("left", True)
            assert c.gripper_busy("left") is True  # its answer is on its way
            c.set_gripper("left", False)
            time.sleep(0.1)  # the old poll's answer (busy = False) arrives meanwhile
            assert c.gripper_busy("left") is True  # dropped: this poll's own answer comes 50 ms after it
            assert _poll_until_done(c, "left")
        finally:
            c.close()
