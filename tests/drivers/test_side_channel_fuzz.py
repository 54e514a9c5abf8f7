"""Property tests of the side channel's two ends on arbitrary datagrams: the server (``handle``) answers
every datagram with one JSON reply and never raises; the client takes only finite numbers from a reply
and fails, when it fails, with a SideChannelError (the cell latches it), never another exception."""

from __future__ import annotations

import json
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.drivers.abb_egm.fake.plant import DictPoses, TrivialGrippers
from forceskills.drivers.abb_egm.side_channel import CommandOrder, SideChannelClient, SideChannelError, handle

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner, max_size=4),
    max_leaves=12)
OPS = st.sampled_from(["set_gripper", "gripper_busy", "named_pose", "gripper_refusal", "mark_end", "nothing"])
REQUEST = st.fixed_dictionaries({"op": OPS}, optional={
    "id": JSON, "name": st.sampled_from(["left", "right", "middle", "hole"]) | JSON, "closed": JSON,
    "session": JSON})


def _loads(reply: bytes) -> dict:
    out = json.loads(reply.decode("utf-8"))
    assert isinstance(out, dict) and isinstance(out["ok"], bool) and "id" in out
    return out


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=200) | JSON.map(lambda x: json.dumps(x).encode()))
def test_the_server_answers_any_datagram_with_one_reply(data: bytes) -> None:
    _loads(handle(data, TrivialGrippers(), DictPoses({"hole": {"rel.z": 0.1}}), order=CommandOrder()))


@settings(max_examples=300, deadline=None)
@given(req=REQUEST)
def test_the_server_answers_any_request_and_applies_only_what_it_acknowledges(req: dict) -> None:
    g = TrivialGrippers()
    rep = _loads(handle(json.dumps(req).encode(), g, DictPoses({"hole": {"rel.z": 0.1}}), order=CommandOrder()))
    if g.commands:  # applied: acknowledged, to a gripper it has
        assert rep["ok"] and req["op"] == "set_gripper" and g.commands[0][0] in ("left", "right")
    if req["op"] == "gripper_refusal" and rep["ok"]:
        assert rep["refusal"] is None or isinstance(rep["refusal"], str)


@settings(max_examples=300, deadline=None)
@given(pose=JSON, ok=st.booleans(), error=JSON, extra=st.dictionaries(st.text(max_size=6), JSON, max_size=3))
def test_the_client_takes_only_finite_poses_from_any_reply(pose: object, ok: bool, error: object,
                                                            extra: dict) -> None:
    c = SideChannelClient("127.0.0.1", 9)
    try:
        rid, payload = c._request("named_pose", name="hole")
        c._looks.start("hole", rid, payload, 0.0)
        reply = {**extra, "id": rid, "ok": ok, "pose": pose, "error": error}
        try:
            c._decode(json.dumps(reply).encode())
        except SideChannelError:
            assert not ok or pose is not None
            return
        got = c._poses.get("hole")
        assert got is None or all(isinstance(v, float) and math.isfinite(v) for v in got.values())
    finally:
        c.close()
