"""The side channel: grippers and named poses beside EGM (which carries joint motion only).

One UDP datagram per request and one per reply, UTF-8 JSON objects::

    {"id": 7, "op": "set_gripper", "name": "left", "closed": true, "session": 81}
                                                                     -> {"id": 7, "ok": true}
    {"id": 8, "op": "gripper_busy", "name": "left"}                  -> {"id": 8, "ok": true, "busy": false}
    {"id": 9, "op": "named_pose", "name": "hole"}                    -> {"id": 9, "ok": true, "pose": {...} | null}
    {"id": 3, "op": "gripper_refusal", "name": "middle"}             -> {"id": 3, "ok": true, "refusal": "..." | null}
    anything else or a failing request                               -> {"id": n, "ok": false, "error": "..."}

Gripper commands are applied in the order the client gave them, whatever order the network delivers
them in: each carries the client's ``session`` (random, per client) and its ``id`` (increasing), and
the server acknowledges a command older than the last it applied to that gripper in that session
without applying it (``"stale": true``). Otherwise a re-sent "close" still in flight when the program
has since sent "open" would close the gripper again after the open, while the program reads the
gripper as open. A real robot's server must do the same (docs/egm.md).

Every request is idempotent, so the client re-sends on a lost reply; a
reply whose id is not the request's is dropped (a late answer to a gripper poll or
command is kept for that gripper). Neither gripper request stalls the loop on a lost
datagram (docs/egm.md): ``set_gripper`` sends its command and waits for the robot's
acknowledgement at most ``poll_wait_s``; until it comes the gripper is busy, and
``gripper_busy`` re-sends the command instead of polling (a poll answered before the
command arrived would report the old motion done). ``gripper_busy``, which a program
calls every control cycle while a gripper moves, waits for its reply at most
``poll_wait_s`` and otherwise answers with the last state the robot reported (busy
until the robot says otherwise). ``named_pose`` (a look, when a state that moves to a
pose from the cell starts) waits for its reply at most ``poll_wait_s`` too, and otherwise
answers :data:`~forceskills.hal.POSE_PENDING`: the state holds and asks again next cycle,
which takes the reply that came meanwhile. On a real YuMi this would be
a RAPID task (SmartGripper, a camera's look-and-move) or RWS; the fake
serves it from its plant's ``grippers`` and ``poses``.
"""

from __future__ import annotations

import json
import math
import secrets
import socket
import time

from forceskills.hal import POSE_PENDING, LinkFailure, PosePending

MAX_BYTES = 8192
#: how a server's error reply begins for a request it does not have (an older server)
UNKNOWN_OP = "unknown op"


class CommandOrder:
    """The server's memory of the last gripper command applied, per gripper: (session, id)."""

    def __init__(self) -> None:
        self.last: dict[str, tuple[int, int]] = {}
        #: commands acknowledged and not applied (older than one applied, or a duplicate of it)
        self.stale_count = 0

    @staticmethod
    def _key(req: dict) -> tuple[int, int] | None:
        session, rid = req.get("session"), req.get("id")
        if type(session) is not int or type(rid) is not int:  # noqa: E721 - JSON's true is an int
            return None
        return session, rid

    def stale(self, name: str, req: dict) -> bool:
        """Whether the command ``req`` for gripper ``name`` is older than (or the same as) the last one
        applied to it in its session: acknowledged, not applied. One without an integer session and id
        (an older client) is never stale."""
        key, last = self._key(req), self.last.get(name)
        if key is None or last is None or last[0] != key[0] or key[1] > last[1]:
            return False
        self.stale_count += 1
        return True

    def applied(self, name: str, req: dict) -> None:
        """``req`` was applied to gripper ``name`` (a command that failed is not: its re-send is applied,
        and refused, again)."""
        key = self._key(req)
        if key is not None:
            self.last[name] = key


def handle(request: bytes, grippers, poses, ops=None, order: CommandOrder | None = None) -> bytes:
    """The server side: one reply for one request datagram (never raises). ``ops``: further operations
    of the plant, name -> callable(request dict) -> reply dict; ``order``: the server's
    :class:`CommandOrder` (None: every command is applied as it comes)."""
    rid = None
    try:
        req = json.loads(request.decode("utf-8"))
        if not isinstance(req, dict):
            raise ValueError("a request is a JSON object")
        rid = req.get("id")
        op = req.get("op")
        if op == "set_gripper":
            if grippers is None:
                raise ValueError("this robot has no grippers")
            name, closed = str(req["name"]), bool(req["closed"])
            out: dict = {"ok": True}
            if order is not None and order.stale(name, req):
                out["stale"] = True
            else:
                grippers.set_gripper(name, closed)
                if order is not None:
                    order.applied(name, req)
        elif op == "gripper_busy":
            if grippers is None:
                raise ValueError("this robot has no grippers")
            out = {"ok": True, "busy": bool(grippers.gripper_busy(str(req["name"])))}
        elif op == "gripper_refusal":  # asked before motion: why the robot cannot command this gripper
            if grippers is None:
                refusal: str | None = f"gripper '{req['name']}': this robot has no gripper"
            else:
                ask = getattr(grippers, "gripper_refusal", None)
                refusal = ask(str(req["name"])) if callable(ask) else None
            out = {"ok": True, "refusal": refusal}
        elif op == "named_pose":
            pose = None if poses is None else poses.named_pose(str(req["name"]))
            out = {"ok": True, "pose": pose}
        elif ops and op in ops:
            out = dict(ops[op](req))
            out["ok"] = True
        else:
            raise ValueError(f"{UNKNOWN_OP} {op!r}")
    except Exception as exc:  # a bad request gets an error reply, not a dead server
        out = {"ok": False, "error": str(exc) or type(exc).__name__}
    out["id"] = rid
    return json.dumps(out).encode("utf-8")


class SideChannelError(LinkFailure):
    """The side channel answered, refusing the request (an unknown gripper, a failing look)."""


def _pose_values(name: str, pose: object) -> dict[str, float] | None:
    """A look's answer as axis -> finite value (None: the robot does not know the name); anything else
    is a SideChannelError, not a target for the controller."""
    if pose is None:
        return None
    if not isinstance(pose, dict):
        raise SideChannelError(f"side channel named_pose '{name}': the pose is not an object: {pose!r:.60}")
    out: dict[str, float] = {}
    for k, v in pose.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SideChannelError(f"side channel named_pose '{name}': {k!s:.40} = {v!r:.40} is not a finite number")
        out[str(k)] = float(v)
    return out


class _Outstanding:
    """The requests of one kind (``op``) sent from inside the loop and not answered yet, one per key (a
    gripper's name, a pose's): (id, datagram, first sent, last sent), by key and by id; ``late``
    counts the cycles whose wait ended before the answer."""

    def __init__(self, op: str) -> None:
        self.op = op
        self.by_key: dict[str, tuple[int, bytes, float, float]] = {}
        self.by_id: dict[int, str] = {}
        self.late = 0

    def start(self, key: str, rid: int, payload: bytes, now: float) -> None:
        self.by_key[key] = (rid, payload, now, now)
        self.by_id[rid] = key

    def take(self, rid: int | None) -> str | None:
        """The key an answer with id ``rid`` belongs to (no longer outstanding), or None."""
        key = self.by_id.pop(rid, None) if rid is not None else None
        if key is not None:
            self.by_key.pop(key, None)
        return key

    def forget(self, key: str) -> None:
        req = self.by_key.pop(key, None)
        if req is not None:
            self.by_id.pop(req[0], None)


class SideChannelClient:
    """Grippers and poses of a remote robot (a :class:`~forceskills.hal.GripperPort` and
    :class:`~forceskills.hal.PoseSource`)."""

    def __init__(self, host: str, port: int, timeout_s: float = 0.1, retries: int = 5,
                 poll_wait_s: float = 0.002) -> None:
        self.addr = (host, int(port))
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        #: how long a request from inside the loop (poll, command, look) waits for its reply in a cycle
        self.poll_wait_s = float(poll_wait_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
        self._id = 0
        #: this client's gripper commands, told apart from another client's (CommandOrder)
        self.session = secrets.randbits(48)
        self.resent = 0
        #: per gripper: the last state the robot reported; per pose name: answers not yet taken
        self._busy: dict[str, bool] = {}
        self._poses: dict[str, dict | None] = {}
        #: what is outstanding: gripper polls, gripper commands (awaiting their acknowledgement), looks
        self._polls = _Outstanding("gripper_busy")
        self._commands = _Outstanding("set_gripper")
        self._looks = _Outstanding("named_pose")

    @property
    def polls_late(self) -> int:
        """Gripper polls answered only after their cycle's wait (the cycle used the last known state)."""
        return self._polls.late

    @property
    def commands_late(self) -> int:
        """Gripper commands acknowledged only after their cycle's wait (the gripper counted busy)."""
        return self._commands.late

    @property
    def looks_late(self) -> int:
        """Looks answered only after their cycle's wait (the state held: POSE_PENDING)."""
        return self._looks.late

    def call(self, op: str, **args) -> dict:
        """Any request (the plant's own operations); the reply, or LinkFailure."""
        return self._call(op, **args)

    def _request(self, op: str, **args) -> tuple[int, bytes]:
        """A new request: its id and its datagram (re-sent as it is when its reply is lost)."""
        self._id += 1
        return self._id, json.dumps({"id": self._id, "op": op, **args}).encode("utf-8")

    def _no_reply(self, op: str) -> LinkFailure:
        return LinkFailure(f"side channel at {self.addr[0]}:{self.addr[1]}: no reply to {op} "
                           f"after {self.retries} tries")

    def _call(self, op: str, **args) -> dict:
        rid, payload = self._request(op, **args)
        for attempt in range(self.retries):
            if attempt:
                self.resent += 1
            self._send(payload)
            end = time.monotonic() + self.timeout_s
            while (data := self._receive(end)) is not None:
                rep = self._decode(data)
                if rep is not None and type(rep.get("id")) is int and rep.get("id") == rid:  # noqa: E721
                    if not rep.get("ok"):
                        raise SideChannelError(f"side channel {op}: {rep.get('error', 'failed')}")
                    return rep
        raise self._no_reply(op)

    def _decode(self, data: bytes) -> dict | None:
        """A reply as a dict (None: not one); an answer to an outstanding request goes where it belongs
        (a gripper's state, a pose), a refusal of one raises SideChannelError."""
        try:
            rep = json.loads(data.decode("utf-8"))
        except ValueError:
            return None
        if not isinstance(rep, dict):
            return None
        rid = rep.get("id")
        if type(rid) is not int:  # noqa: E721 - JSON's true is an int to Python and equals request 1
            rid = None
        for out in (self._commands, self._looks, self._polls):
            key = out.take(rid)
            if key is None:
                continue
            if not rep.get("ok"):
                raise SideChannelError(f"side channel {out.op}: {rep.get('error', 'failed')}")
            if out is self._looks:
                self._poses[key] = _pose_values(key, rep.get("pose"))
            elif out is self._polls:
                self._busy[key] = bool(rep.get("busy"))
            break
        return rep

    def _ask(self, out: _Outstanding, key: str, now: float, **args) -> bool:
        """Send ``out``'s request for ``key`` if none is outstanding, else keep it alive (re-sent after
        ``timeout_s``; a LinkFailure after ``retries`` tries); then wait for its answer at most
        ``poll_wait_s``. True when answered."""
        req = out.by_key.get(key)
        if req is None:
            rid, payload = self._request(out.op, name=key, **args)
            out.start(key, rid, payload, now)
            self._send(payload)
        elif now - req[2] > self.timeout_s * self.retries:
            out.forget(key)
            raise self._no_reply(out.op)
        elif now - req[3] > self.timeout_s:  # its reply was lost: the same request again
            self.resent += 1
            out.by_key[key] = (req[0], req[1], req[2], now)
            self._send(req[1])
        end = now + self.poll_wait_s
        while key in out.by_key:
            data = self._receive(end)
            if data is None:
                out.late += 1
                return False
            self._decode(data)
        return True

    def set_gripper(self, name: str, closed: bool) -> None:
        """Send the command and wait for its acknowledgement at most ``poll_wait_s``: a refusal
        that comes within the wait raises here (SideChannelError), a later one from
        :meth:`gripper_busy`, which re-sends a command still unacknowledged after ``timeout_s``.
        A new command for the same gripper replaces one still waiting (its answer is dropped)."""
        self._polls.forget(name)
        self._commands.forget(name)
        self._busy[name] = True  # moving until the robot reports otherwise
        self._ask(self._commands, name, time.monotonic(), closed=bool(closed), session=self.session)

    def gripper_refusal(self, name: str) -> str | None:
        """Why the robot cannot command gripper ``name`` (None: it can, or its server cannot say), asked
        before motion (it waits for the reply: ``timeout_s`` per try, ``retries`` tries). A side channel
        that does not answer raises LinkFailure: a program that needs it is not started."""
        try:
            rep = self._call("gripper_refusal", name=name)
        except SideChannelError as exc:
            if UNKNOWN_OP in str(exc):  # a server without the request: the robot answers in the loop
                return None
            return f"gripper '{name}': {exc}"
        refusal = rep.get("refusal")
        return str(refusal)[:200] if refusal else None

    def gripper_busy(self, name: str) -> bool:
        """Whether gripper ``name`` is still moving, for this control cycle: the answer to this
        cycle's poll if it comes within ``poll_wait_s``, else the last state the robot reported
        (busy before any report). A poll unanswered for ``timeout_s`` is re-sent; one unanswered
        after ``retries`` tries is a LinkFailure, as any request. While the gripper's command is
        unacknowledged, the command is kept alive instead of polling."""
        now = time.monotonic()
        if name in self._commands.by_key:
            self._ask(self._commands, name, now)
            return True  # acknowledged or not, moving: its first poll goes out next cycle
        self._ask(self._polls, name, now)
        return self._busy.get(name, True)

    def _send(self, payload: bytes) -> None:
        """One datagram to the robot; a network that refuses it (unreachable, down) is a LinkFailure,
        which the cell latches as ``communication``, not an exception out of the loop."""
        try:
            self.sock.sendto(payload, self.addr)
        except OSError as exc:
            raise LinkFailure(f"side channel at {self.addr[0]}:{self.addr[1]}: cannot send: "
                              f"{exc.strerror or exc}") from None

    def _receive(self, end: float) -> bytes | None:
        """One datagram before the monotonic time ``end`` (None: none came, or the port refused)."""
        left = end - time.monotonic()
        if left <= 0:
            return None
        self.sock.settimeout(left)
        try:
            return self.sock.recvfrom(MAX_BYTES)[0]
        except (TimeoutError, ConnectionRefusedError):
            return None

    def named_pose(self, name: str) -> dict[str, float] | None | PosePending:
        """The pose ``name`` without stalling the loop: its reply if it comes within
        ``poll_wait_s``, else :data:`~forceskills.hal.POSE_PENDING`. Asked again (next cycle), it
        takes a reply that came meanwhile or waits once more; the look is re-sent after
        ``timeout_s``, and ``retries`` tries without a reply are a LinkFailure. A state left before
        its answer came cancels the look (:meth:`cancel_looks`); its late answer is then dropped."""
        if name not in self._looks.by_key and name in self._poses:  # answered while awaiting another reply
            return self._poses.pop(name)
        if not self._ask(self._looks, name, time.monotonic()):
            return POSE_PENDING
        return self._poses.pop(name, None)

    def cancel_looks(self) -> None:
        """Forget every look not answered yet and every answer not taken yet (the state that asked was
        left): a late answer to one is dropped, and the next ask of its name sends a new look."""
        for key in list(self._looks.by_key):
            self._looks.forget(key)
        self._poses.clear()

    def close(self) -> None:
        self.sock.close()
