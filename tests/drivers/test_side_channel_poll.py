"""The side channel never stalls a control cycle: its gripper polls, gripper commands and looks (named
poses) against a local UDP server on 127.0.0.1 that answers at once, late, never, or with a refusal.
No timing is asserted: what a call returns, and what the server saw, is."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from typing import Callable, Iterator

import pytest

from forceskills.drivers.abb_egm.side_channel import CommandOrder, SideChannelClient, SideChannelError, handle
from forceskills.hal import LinkFailure

#: what a test server does with one request: [] drops it, else (delay s, reply bytes) per datagram to send
Respond = Callable[[dict], list[tuple[float, bytes]]]


@contextlib.contextmanager
def _udp_server(respond: Respond) -> Iterator[tuple[int, list[dict]]]:
    """A side-channel server on 127.0.0.1 (port chosen by the OS) in a thread: every request is kept in
    ``seen`` and answered as ``respond`` says (late replies on timers); stopped and closed on exit."""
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
            for delay_s, out in respond(req):
                if delay_s > 0:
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


def _reply(**rep: object) -> bytes:
    return json.dumps(rep).encode()


def _server(mode: str, delay_s: float = 0.0) -> contextlib.AbstractContextManager[tuple[int, list[dict]]]:
    """Answers gripper_busy with busy = False: at once, after ``delay_s``, never ("drop") or with an error."""

    def respond(req: dict) -> list[tuple[float, bytes]]:
        if req["op"] != "gripper_busy":
            return [(0.0, _reply(id=req["id"], ok=True))]
        if mode == "drop":
            return []
        out = _reply(id=req["id"], ok=True, busy=False) if mode != "refuse" else \
            _reply(id=req["id"], ok=False, error="no gripper 'middle'")
        return [(delay_s if mode == "delay" else 0.0, out)]

    return _udp_server(respond)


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


# ------------------------------------------------------------ gripper commands
def _gripper_server(drop_sets: int = 0, set_delay_s: float = 0.0, refuse: bool = False,
                    polls_moving: int = 2) -> contextlib.AbstractContextManager[tuple[int, list[dict]]]:
    """A gripper as a robot serves it: a command starts a motion that its next ``polls_moving`` polls
    report busy; before any command the gripper is at rest. The first ``drop_sets`` commands are lost
    (marked ``lost`` in ``seen``); acknowledgements come after ``set_delay_s``; ``refuse``: every
    command is refused."""
    moving: dict[str, int] = {}
    dropped = [0]

    def respond(req: dict) -> list[tuple[float, bytes]]:
        if req["op"] == "set_gripper":
            if dropped[0] < drop_sets:
                dropped[0] += 1
                req["lost"] = True  # the dict kept in seen
                return []
            if refuse:
                return [(set_delay_s, _reply(id=req["id"], ok=False, error=f"no gripper '{req['name']}'"))]
            moving[req["name"]] = polls_moving
            return [(set_delay_s, _reply(id=req["id"], ok=True))]
        left = moving.get(req["name"], 0)  # gripper_busy
        moving[req["name"]] = max(0, left - 1)
        return [(0.0, _reply(id=req["id"], ok=True, busy=left > 0))]

    return _udp_server(respond)


def _fast_client(port: int) -> SideChannelClient:
    return SideChannelClient("127.0.0.1", port, timeout_s=0.05, retries=3, poll_wait_s=0.005)


def test_a_command_nobody_acknowledges_does_not_block_and_fails_on_a_later_poll() -> None:
    """Before issue 15's stop 26 ``set_gripper`` waited for its reply: up to ``retries`` ×
    ``timeout_s`` inside one control cycle (0.5 s by default, against EGM's 50 ms timeout)."""
    with _gripper_server(drop_sets=1 << 30) as (port, seen):
        c = _fast_client(port)
        try:
            c.set_gripper("left", True)  # returns: the command is on its way
            assert c.commands_late == 1
            answers = []
            with pytest.raises(LinkFailure, match="no reply to set_gripper after 3 tries"):
                for _ in range(400):  # 400 cycles of 5 ms at most: bounded
                    answers.append(c.gripper_busy("left"))
        finally:
            c.close()
    assert len(answers) >= 2 and all(answers)  # busy until the failure, never done
    assert {r["op"] for r in seen} == {"set_gripper"}  # no poll while the command is unacknowledged
    assert len(seen) >= 2 and len({r["id"] for r in seen}) == 1  # the same command re-sent


def test_a_lost_command_is_resent_before_any_poll_so_the_old_motion_never_reads_as_done() -> None:
    """A poll answered before the command arrived would report the gripper at rest: the program
    would take a motion that never started for one finished."""
    with _gripper_server(drop_sets=1) as (port, seen):
        c = _fast_client(port)
        try:
            c.set_gripper("left", True)
            done = False
            for _ in range(400):
                if not c.gripper_busy("left"):
                    done = True
                    break
                time.sleep(0.005)
        finally:
            c.close()
    assert done
    ops = [(r["op"], r.get("lost", False)) for r in seen]
    first_poll = ops.index(("gripper_busy", False))
    assert ops[0] == ("set_gripper", True)  # lost
    assert set(ops[1:first_poll]) == {("set_gripper", False)}  # re-sent until acknowledged; no poll before
    assert ops[first_poll:] == [("gripper_busy", False)] * 3  # busy twice, then at rest
    assert c.resent >= 1


def test_a_refusal_within_the_wait_raises_from_the_command_itself() -> None:
    with _gripper_server(refuse=True) as (port, _seen):
        c = SideChannelClient("127.0.0.1", port, timeout_s=0.05, retries=3, poll_wait_s=0.5)
        try:
            with pytest.raises(SideChannelError, match="set_gripper: no gripper 'middle'"):
                c.set_gripper("middle", True)
        finally:
            c.close()


def test_a_late_refusal_is_raised_by_a_later_poll() -> None:
    with _gripper_server(refuse=True, set_delay_s=0.03) as (port, seen):
        c = _fast_client(port)
        try:
            c.set_gripper("middle", True)  # the refusal is not back within the 5 ms wait
            with pytest.raises(SideChannelError, match="set_gripper: no gripper 'middle'"):
                for _ in range(400):
                    assert c.gripper_busy("middle") is True
                    time.sleep(0.005)
        finally:
            c.close()
    assert {r["op"] for r in seen} == {"set_gripper"}


# ------------------------------------------------------------ looks (named poses)
def _look_server(pose: object, delay_s: float = 0.0, answer: bool = True,
                 refuse: bool = False) -> contextlib.AbstractContextManager[tuple[int, list[dict]]]:
    """Answers named_pose with ``pose`` (raw JSON text when a str) after ``delay_s``; never when not
    ``answer``; with an error when ``refuse``."""

    def respond(req: dict) -> list[tuple[float, bytes]]:
        if not answer:
            return []
        if refuse:
            out = _reply(id=req["id"], ok=False, error="the camera sees no part")
        elif isinstance(pose, str):
            out = ('{"id": %d, "ok": true, "pose": %s}' % (req["id"], pose)).encode()
        else:
            out = _reply(id=req["id"], ok=True, pose=pose)
        return [(delay_s, out)]

    return _udp_server(respond)


def _look_until_answered(c: SideChannelClient, name: str, limit: int = 400) -> tuple[object, int]:
    """Ask as the executor does, once per cycle, until the answer is not POSE_PENDING: (answer, pending asks)."""
    from forceskills.hal import POSE_PENDING

    for k in range(limit):
        got = c.named_pose(name)
        if got is not POSE_PENDING:
            return got, k
        time.sleep(0.005)
    raise AssertionError("no answer")


def test_a_late_look_is_pending_and_then_taken_on_a_later_ask() -> None:
    """Before issue 15's stop 26 ``named_pose`` waited for its reply: a camera's look of 100 ms stalled the
    loop for 100 ms, against EGM's 50 ms timeout."""
    with _look_server({"rel.z": -0.03, "rel.x": 1}, delay_s=0.05) as (port, seen):
        c = SideChannelClient("127.0.0.1", port, timeout_s=1.0, retries=3, poll_wait_s=0.005)
        try:
            got, pending = _look_until_answered(c, "appr_ins")
        finally:
            c.close()
    assert got == {"rel.z": -0.03, "rel.x": 1.0} and isinstance(got["rel.x"], float)
    assert pending >= 1 and c.looks_late == pending
    assert len(seen) == 1  # asked once, its answer taken by a later ask


def test_a_cancelled_look_is_dropped_and_the_next_ask_is_a_new_look() -> None:
    """A state left before its look was answered cancels it: the same name asked later (another state)
    gets a new look, not the old one's late answer, which may show the part where it was before. Each
    answer here is the pose as the camera saw it when asked (request n: rel.z = -n mm); the first comes
    after 50 ms, while the second look waits for its own answer (100 ms), and is dropped."""
    asked = {"n": 0}

    def respond(req: dict) -> list[tuple[float, bytes]]:
        asked["n"] += 1
        n = asked["n"]
        return [(0.05 * n, _reply(id=req["id"], ok=True, pose={"rel.z": -0.001 * n}))]

    from forceskills.hal import POSE_PENDING

    with _udp_server(respond) as (port, seen):
        c = SideChannelClient("127.0.0.1", port, timeout_s=1.0, retries=3, poll_wait_s=0.005)
        try:
            assert c.named_pose("hole") is POSE_PENDING
            c.cancel_looks()
            got, _pending = _look_until_answered(c, "hole")
        finally:
            c.close()
    assert got == {"rel.z": -0.002}  # the second look's answer, not the first's (-0.001)
    assert len(seen) == 2 and seen[0]["id"] != seen[1]["id"]


def test_an_answer_that_came_before_the_cancel_is_not_kept_for_the_next_ask() -> None:
    """The answer arrived (taken off the socket while the client waited for another reply) but no state
    took it before the program left the state: the next ask of the name is a new look."""
    asked = {"n": 0}

    def respond(req: dict) -> list[tuple[float, bytes]]:
        if req["op"] != "named_pose":
            return [(0.0, _reply(id=req["id"], ok=True, busy=False))]
        asked["n"] += 1
        return [(0.0, _reply(id=req["id"], ok=True, pose={"rel.z": -0.001 * asked["n"]}))]

    with _udp_server(respond) as (port, seen):
        c = SideChannelClient("127.0.0.1", port, timeout_s=1.0, retries=3, poll_wait_s=0.2)
        try:
            # two looks in one cycle: the second's wait takes the first's answer off the socket too
            c.poll_wait_s = 0.0
            c.named_pose("hole")
            c.poll_wait_s = 0.2
            assert c.named_pose("peg") == {"rel.z": -0.002}
            c.cancel_looks()
            assert c.named_pose("hole") == {"rel.z": -0.003}
        finally:
            c.close()
    assert [r["name"] for r in seen] == ["hole", "peg", "hole"]


def test_an_unknown_pose_is_none() -> None:
    with _look_server(None) as (port, _seen):
        c = SideChannelClient("127.0.0.1", port, timeout_s=1.0, retries=3, poll_wait_s=0.5)
        try:
            assert c.named_pose("nothing") is None
        finally:
            c.close()


@pytest.mark.parametrize("pose, needle", [
    ('{"rel.z": NaN}', "rel.z = nan is not a finite number"),
    ('{"rel.z": "near"}', "is not a finite number"),
    ('{"rel.z": true}', "is not a finite number"),
    ('[1, 2]', "the pose is not an object"),
])
def test_a_pose_that_is_not_finite_numbers_is_a_side_channel_error(pose: str, needle: str) -> None:
    """Nothing but finite numbers becomes a target of the controller."""
    with _look_server(pose) as (port, _seen):
        c = SideChannelClient("127.0.0.1", port, timeout_s=1.0, retries=3, poll_wait_s=0.5)
        try:
            with pytest.raises(SideChannelError, match=needle):
                c.named_pose("appr_ins")
        finally:
            c.close()


def test_a_refused_look_is_a_side_channel_error() -> None:
    with _look_server(None, refuse=True) as (port, _seen):
        c = SideChannelClient("127.0.0.1", port, timeout_s=1.0, retries=3, poll_wait_s=0.5)
        try:
            with pytest.raises(SideChannelError, match="named_pose: the camera sees no part"):
                c.named_pose("appr_ins")
        finally:
            c.close()


def test_a_look_nobody_answers_is_resent_and_then_a_link_failure() -> None:
    from forceskills.hal import POSE_PENDING

    with _look_server(None, answer=False) as (port, seen):
        c = _fast_client(port)
        try:
            answers = []
            with pytest.raises(LinkFailure, match="no reply to named_pose after 3 tries"):
                for _ in range(400):  # bounded
                    answers.append(c.named_pose("appr_ins"))
        finally:
            c.close()
    assert len(answers) >= 2 and all(a is POSE_PENDING for a in answers)
    assert len(seen) >= 2 and len({r["id"] for r in seen}) == 1  # the same request re-sent


def test_a_reply_whose_id_is_not_an_integer_is_not_the_answer_to_request_1() -> None:
    """JSON's ``true`` is an int to Python and equal to 1: a garbled reply ``{"id": true, ...}`` must
    not answer the first request."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    c = _fast_client(sock.getsockname()[1])
    try:
        c.set_gripper("left", True)  # request 1: no answer within its wait
        data, addr = sock.recvfrom(8192)
        assert json.loads(data)["id"] == 1
        sock.sendto(b'{"id": true, "ok": false, "error": "garbled"}', addr)
        sock.sendto(b'{"id": 1.0, "ok": false, "error": "garbled"}', addr)
        time.sleep(0.01)
        assert c.gripper_busy("left") is True  # neither refused it: the command still awaits its answer
        sock.sendto(b'{"id": 1, "ok": true}', addr)
        sock.settimeout(0.005)
        ops = []
        for _ in range(100):  # the real answer acknowledges it: the polls begin
            c.gripper_busy("left")
            with contextlib.suppress(TimeoutError):
                ops.append(json.loads(sock.recvfrom(8192)[0])["op"])
            if "gripper_busy" in ops:
                break
        assert "gripper_busy" in ops
    finally:
        c.close()
        sock.close()


@pytest.mark.parametrize("ask", ["set_gripper", "gripper_busy", "named_pose"])
def test_a_datagram_the_network_refuses_is_a_link_failure_not_an_os_error(ask: str) -> None:
    """sendto raising (a network down, unreachable; here port 0, which Linux refuses) must reach the
    cell as a LinkFailure, which it latches as ``communication``: an OSError would leave the loop."""
    c = SideChannelClient("127.0.0.1", 0, timeout_s=0.05, retries=3, poll_wait_s=0.005)
    try:
        with pytest.raises(LinkFailure, match="cannot send"):
            if ask == "set_gripper":
                c.set_gripper("left", True)
            elif ask == "gripper_busy":
                c.gripper_busy("left")
            else:
                c.named_pose("appr_ins")
    finally:
        c.close()


# ------------------------------------------------------------ the order of gripper commands (server side)
class _Grippers:
    def __init__(self) -> None:
        self.closed = {"left": False, "right": False}
        self.applied: list[tuple[str, bool]] = []

    def set_gripper(self, name: str, closed: bool) -> None:
        if name not in self.closed:
            raise KeyError(f"no gripper '{name}'")
        self.closed[name] = closed
        self.applied.append((name, closed))

    def gripper_busy(self, name: str) -> bool:
        return False


def _cmd(rid: object, name: str, closed: bool, session: object = 7) -> bytes:
    return json.dumps({"id": rid, "op": "set_gripper", "name": name, "closed": closed, "session": session}).encode()


def test_a_stale_command_delivered_after_a_newer_one_is_acknowledged_and_not_applied() -> None:
    """'close' (id 5) re-sent, then 'open' (id 9): the network delivers the open first, then the close's
    copy. Applied as it came, the gripper would end closed while the program reads it open."""
    g, order = _Grippers(), CommandOrder()
    replies = [json.loads(handle(_cmd(i, "left", c), g, None, order=order)) for i, c in ((9, False), (5, True))]
    assert replies == [{"ok": True, "id": 9}, {"ok": True, "stale": True, "id": 5}]
    assert g.closed["left"] is False and g.applied == [("left", False)] and order.stale_count == 1
    # the same command again (a re-send whose first copy arrived) is not applied twice
    handle(_cmd(9, "left", False), g, None, order=order)
    assert g.applied == [("left", False)] and order.stale_count == 2
    # the order is per gripper, and per session: a new client (ids from 1 again) is applied
    handle(_cmd(3, "right", True), g, None, order=order)
    handle(_cmd(1, "left", True, session=8), g, None, order=order)
    assert g.applied == [("left", False), ("right", True), ("left", True)]
    # without a session (or with one that is not an integer), or without an order: applied as it comes
    for req in (_cmd(2, "left", False, session=None), _cmd(1, "left", True, session=True)):
        handle(req, g, None, order=order)
    handle(_cmd(1, "left", False, session=8), g, None)
    assert g.applied[-3:] == [("left", False), ("left", True), ("left", False)]



def test_a_refused_command_is_refused_again_when_re_sent() -> None:
    """Its refusal may be the reply that was lost: the re-send (same id) is applied, and refused, again,
    not acknowledged as a duplicate of a command that never took effect."""
    g, order = _Grippers(), CommandOrder()
    first = json.loads(handle(_cmd(4, "middle", True), g, None, order=order))
    again = json.loads(handle(_cmd(4, "middle", True), g, None, order=order))
    assert not first["ok"] and not again["ok"] and "middle" in again["error"] and order.stale_count == 0


def test_the_client_sends_its_session_with_each_command_and_keeps_it() -> None:
    with _gripper_server() as (port, seen):
        c = _fast_client(port)
        try:
            c.set_gripper("left", True)
            c.set_gripper("left", False)
        finally:
            c.close()
    sets = [r for r in seen if r["op"] == "set_gripper"]
    assert [r["session"] for r in sets] == [c.session, c.session] and sets[0]["id"] < sets[1]["id"]
    assert SideChannelClient("127.0.0.1", port).session != c.session  # another client, another session


# ------------------------------------------------------------ grippers checked before motion
def _refusal_server(grippers: object) -> contextlib.AbstractContextManager[tuple[int, list[dict]]]:
    """The real server side (``handle``) over a plant's grippers (None: a robot without any)."""
    return _udp_server(lambda req: [(0.0, handle(json.dumps(req).encode(), grippers, None))])


def test_the_robot_says_which_grippers_it_has_before_motion() -> None:
    from forceskills.drivers.abb_egm.fake.plant import TrivialGrippers

    g = TrivialGrippers(("left", "right"))
    with _refusal_server(g) as (port, seen):
        c = _client(port)
        try:
            assert c.gripper_refusal("left") is None
            assert c.gripper_refusal("middle") == "no gripper 'middle'; grippers: left, right"
        finally:
            c.close()
    assert [r["op"] for r in seen] == ["gripper_refusal"] * 2 and g.commands == []  # asked, never commanded
    with _refusal_server(None) as (port, _seen):
        c = _client(port)
        try:
            assert c.gripper_refusal("left") == "gripper 'left': this robot has no gripper"
        finally:
            c.close()


def test_a_server_that_cannot_say_leaves_the_grippers_to_the_robot_in_the_loop() -> None:
    """An older server (no ``gripper_refusal``), or grippers that do not know their names: no refusal
    before motion; the robot refuses a command it cannot take, in the loop (``side_channel``)."""
    with _udp_server(lambda req: [(0.0, _reply(id=req["id"], ok=False, error=f"unknown op {req['op']!r}"))]) \
            as (port, _seen):
        c = _client(port)
        try:
            assert c.gripper_refusal("middle") is None
        finally:
            c.close()
    with _refusal_server(_Grippers()) as (port, _seen):  # no gripper_refusal of its own
        c = _client(port)
        try:
            assert c.gripper_refusal("middle") is None
        finally:
            c.close()


def test_a_side_channel_that_does_not_answer_the_check_is_a_link_failure() -> None:
    with _udp_server(lambda req: []) as (port, seen):
        c = _fast_client(port)
        try:
            with pytest.raises(LinkFailure, match="no reply to gripper_refusal after 3 tries"):
                c.gripper_refusal("left")
        finally:
            c.close()
    assert len(seen) == 3


class _Robot:
    def __init__(self) -> None:
        self.faults: list[tuple[str, str]] = []

    def report_fault(self, fault: str, detail: str) -> None:
        self.faults.append((fault, detail))


def test_a_refusal_in_the_loop_latches_side_channel_and_silence_latches_communication() -> None:
    """The cell's ports over the side channel never raise in the loop: a refused command latches the
    driver's fault ``side_channel``, a side channel gone silent ``communication``; the gripper reads
    busy meanwhile (nothing moves on to the next state)."""
    from forceskills.scenarios.driver_cells import _SidePorts

    with _gripper_server(refuse=True) as (port, _seen):
        robot = _Robot()
        ports = _SidePorts(SideChannelClient("127.0.0.1", port, timeout_s=0.05, retries=3, poll_wait_s=0.5), robot)
        try:
            ports.set_gripper("middle", True)
        finally:
            ports.client.close()
    assert robot.faults == [("side_channel", "side channel: side channel set_gripper: no gripper 'middle'")]
    with _udp_server(lambda req: []) as (port, _seen):
        robot = _Robot()
        ports = _SidePorts(_fast_client(port), robot)
        try:
            ports.set_gripper("left", True)
            busy = [ports.gripper_busy("left") for _ in range(200) if not robot.faults]
        finally:
            ports.client.close()
    assert all(busy) and robot.faults[0][0] == "communication"
    assert "no reply to set_gripper after 3 tries" in robot.faults[0][1]
