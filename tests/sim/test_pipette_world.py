"""The pipette world's direct part offset (the recorder's tip depth) is the poses' product to the bit."""

from __future__ import annotations

import mujoco
import numpy as np

from forceskills.scenarios.cells import make_pipette_cell


def test_part_offset_is_the_pose_product_to_the_bit() -> None:
    sim = make_pipette_cell("full", {})
    w, d = sim.world, sim.world.data
    rng = np.random.default_rng(3)
    m9 = np.zeros(9)
    for _ in range(500):
        for name in ("body", "plunger"):  # random poses of both parts
            q = rng.normal(size=4)
            mujoco.mju_quat2Mat(m9, q / np.linalg.norm(q))
            b = w._part_body[name]
            d.xmat[b], d.xpos[b] = m9, rng.normal(size=3) * 0.3
        B, P = w.part_pose("body"), w.part_pose("plunger")
        assert np.array_equal(w.part_offset("plunger", "body"), B.rotation.T @ (P.translation - B.translation))
    sim.close()
