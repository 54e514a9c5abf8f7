"""The Franka Hand through libfranka's gripper interface, as a :class:`~forceskills.hal.GripperPort`.

libfranka's ``Gripper.move``/``grasp`` block until the fingers stop and hold
Python's GIL while they do, so the hand is driven from its own small process
(``python -m forceskills.drivers.franka.gripper``): ``set_gripper`` sends the
command and returns at once; ``gripper_busy`` is True until that process
reports the motion done. ``closed=True`` grasps (``grasp_width`` m at
``force`` N, success within ±``epsilon`` m), ``closed=False`` opens to
``open_width`` m. The result of the last motion is in :attr:`FrankaGripper.last`; a motion that
failed (libfranka's exception, e.g. a grasp whose fingers settled outside ``width`` ± ``epsilon``, or
``False`` from it) and a gripper process that ended are a LinkFailure from :meth:`gripper_busy` or
:meth:`FrankaGripper.set_gripper`, which the cell latches as the fault ``gripper``: the program never
takes a failed grasp for a part held.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from forceskills.errors import ConfigError
from forceskills.hal import LinkFailure

#: the reply that stands for the hand's process gone (its pipe closed)
_ENDED = "the gripper process ended"


@dataclass(frozen=True)
class GripperConfig:
    """Motion parameters of the hand (m, m/s, N)."""

    open_width: float = 0.08
    grasp_width: float = 0.0
    speed: float = 0.05
    force: float = 20.0
    epsilon: float = 0.08
    #: the names a program may use for this hand
    names: tuple[str, ...] = ("follower", "right", "hand")
    connect_timeout_s: float = 10.0
    #: a motion not reported done this long after it was sent is a failure (the hand's process frozen,
    #: or the hand stuck): None, the full travel at ``speed`` plus 3 s (4.6 s by default)
    motion_timeout_s: float | None = None
    backend: str | None = None


class FrankaGripper:
    """The hand of one Franka arm (non-blocking; see the module doc)."""

    def __init__(self, host: str, config: GripperConfig | None = None) -> None:
        self.host = str(host)
        self.config = cfg = config or GripperConfig()
        self._busy = False
        self._op = ""
        self._inflight = 0
        self._closed = False
        self._deadline = 0.0
        self._motion_s = (cfg.open_width / cfg.speed + 3.0 if cfg.motion_timeout_s is None
                          else float(cfg.motion_timeout_s))
        if not (math.isfinite(self._motion_s) and self._motion_s > 0):
            raise ConfigError(f"the hand's motion timeout must be a positive number of seconds, got {self._motion_s}")
        #: the outcome of the last motion: ``{"ok": bool, "width": float}`` or ``{"error": str}``
        self.last: dict[str, Any] = {}
        cmd_r, cmd_w = os.pipe()
        out_r, out_w = os.pipe()
        self._cmd = Connection(cmd_w, readable=False)
        self._out = Connection(out_r, writable=False)
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "forceskills.drivers.franka.gripper", self.host,
                 json.dumps({"backend": cfg.backend}), str(cmd_r), str(out_w)],
                pass_fds=(cmd_r, out_w), stdin=subprocess.DEVNULL, close_fds=True)
        finally:
            os.close(cmd_r)
            os.close(out_w)
        reply = self._reply(cfg.connect_timeout_s)
        if reply is None or "error" in reply:
            why = "no answer" if reply is None else reply["error"]
            self.close()
            raise LinkFailure(f"cannot reach the Franka Hand at {self.host}: {why}")
        self.width = float(reply.get("width", float("nan")))

    def _reply(self, timeout: float) -> dict[str, Any] | None:
        try:
            if self._out.poll(timeout):
                return json.loads(self._out.recv_bytes().decode())
        except (EOFError, OSError, ValueError):
            return {"error": _ENDED}
        return None

    def gripper_refusal(self, name: str) -> str | None:
        """Why ``name`` is not this hand's (None when it is): asked before motion."""
        if name not in self.config.names:
            return f"this cell's gripper is named {', '.join(self.config.names)}, not '{name}'"
        return None

    def _name(self, name: str) -> None:
        why = self.gripper_refusal(name)
        if why:
            raise ConfigError(why)

    def set_gripper(self, name: str, closed: bool) -> None:
        """Start grasping (``closed``) or opening; returns at once."""
        self._name(name)
        c = self.config
        msg = ({"op": "grasp", "width": c.grasp_width, "speed": c.speed, "force": c.force, "epsilon": c.epsilon}
               if closed else {"op": "move", "width": c.open_width, "speed": c.speed})
        try:
            self._cmd.send_bytes(json.dumps(msg).encode())
        except (EOFError, OSError):
            self.last = {"error": _ENDED}
            self._busy, self._inflight = False, 0
            raise LinkFailure(f"Franka Hand at {self.host}: {_ENDED}") from None
        self._op = str(msg["op"])
        self._inflight += 1  # the hand's process takes its commands in order, one reply each
        # queued behind a running motion, this one's time starts when that one's ends at the latest
        self._deadline = (max(self._deadline, time.monotonic()) if self._busy else time.monotonic()) + self._motion_s
        self._busy = True

    def gripper_busy(self, name: str) -> bool:
        """True until the hand reports the last command's motion done (a command sent while another
        still ran is answered after it: the earlier reply does not end the later motion). The last
        command's motion failing is a LinkFailure (its outcome is in :attr:`last`)."""
        self._name(name)
        while self._busy:
            reply = self._reply(0.0)
            if reply is None:
                if time.monotonic() > self._deadline:  # a frozen process never sends EOF
                    self._busy, self._inflight = False, 0
                    self.last = {"error": "no answer"}
                    raise LinkFailure(f"Franka Hand at {self.host}: {self._op}: not done within "
                                      f"{self._motion_s:g} s (the hand's process does not answer)")
                break
            self.last = reply
            self.width = float(reply.get("width", self.width))
            ended = reply.get("error") == _ENDED
            self._inflight = 0 if ended else self._inflight - 1
            if self._inflight > 0:
                continue  # an earlier command's reply: the last one still moves
            self._busy = False
            if "error" in reply or reply.get("ok") is not True:
                why = reply.get("error") or f"the hand reports it failed (width {self.width * 1e3:.1f} mm)"
                raise LinkFailure(f"Franka Hand at {self.host}: {self._op}: {why}")
        return self._busy

    def close(self) -> None:
        """Stop the gripper process (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._cmd.send_bytes(json.dumps({"op": "quit"}).encode())
        except (EOFError, OSError):
            pass
        try:
            self._proc.wait(2.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(1.0)
        for conn in (self._cmd, self._out):
            try:
                conn.close()
            except OSError:
                pass


def _serve(host: str, cfg: dict[str, Any], cmd: Connection, out: Connection) -> None:
    import importlib

    def send(d: dict[str, Any]) -> None:
        out.send_bytes(json.dumps(d).encode())

    try:
        lib = importlib.import_module(cfg.get("backend") or "pylibfranka")
        g = lib.Gripper(host)
        send({"ready": True, "width": float(g.read_once().width)})
    except Exception as exc:  # noqa: BLE001 - one line to the driver
        send({"error": " ".join(f"{type(exc).__name__}: {exc}".split())})
        return
    while True:
        try:
            msg = json.loads(cmd.recv_bytes().decode())
        except (EOFError, OSError):
            return
        op = msg.get("op")
        if op == "quit":
            return
        t0 = time.monotonic()
        try:
            if op == "grasp":
                ok = bool(g.grasp(msg["width"], msg["speed"], msg["force"], msg["epsilon"], msg["epsilon"]))
            else:
                ok = bool(g.move(msg["width"], msg["speed"]))
            send({"ok": ok, "width": float(g.read_once().width), "time_s": time.monotonic() - t0})
        except Exception as exc:  # noqa: BLE001
            send({"error": " ".join(f"{type(exc).__name__}: {exc}".split()), "time_s": time.monotonic() - t0})


if __name__ == "__main__":  # FrankaGripper starts this module as its process
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # it ends when FrankaGripper's pipe closes (Ctrl-C: io_loop)
    _serve(sys.argv[1], json.loads(sys.argv[2]), Connection(int(sys.argv[3]), writable=False),
           Connection(int(sys.argv[4]), readable=False))
