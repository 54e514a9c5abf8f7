"""Micro-benchmark (not a test): x, J and J̇q̇ (and x, J alone) of the dual-arm relative task.

Run: python benchmarks/bench_tasks.py
"""

from __future__ import annotations

import time

import numpy as np

import forceskills as fs
from forceskills.tasks import COMPONENTS, PoseTask


def main(n: int = 5000) -> None:
    robot = fs.load_robot("yumi")
    task = PoseTask(robot, "tcp_right", "tcp_left", COMPONENTS)
    rng = np.random.default_rng(0)
    qs = [robot.random_configuration(rng) for _ in range(64)]
    vs = [rng.normal(size=robot.nq) for _ in range(64)]
    times = np.empty(n)
    for k in range(n):
        q, v = qs[k % 64], vs[k % 64]
        t0 = time.perf_counter()
        task.evaluate(q, v)
        times[k] = time.perf_counter() - t0
    us = times * 1e6
    print(f"dual-arm relative task (14 joints, 6 components), x + J + dJdq per call, {n} calls:")
    print(f"  median {np.median(us):.1f} us   p99 {np.percentile(us, 99):.1f} us   max {us.max():.1f} us")
    # the parts: forward kinematics + Jacobians (Pinocchio) alone
    t0 = time.perf_counter()
    for k in range(n):
        robot.update_kinematics(qs[k % 64], vs[k % 64])
    print(f"  of which Pinocchio kinematics pass: {(time.perf_counter() - t0) / n * 1e6:.1f} us")
    # x and J only (the wrench estimators' evaluation: no velocities)
    for k in range(n):
        q = qs[k % 64]
        t0 = time.perf_counter()
        task.evaluate_jacobian(q)
        times[k] = time.perf_counter() - t0
    us = times * 1e6
    print(f"x + J only (evaluate_jacobian): median {np.median(us):.1f} us   p99 {np.percentile(us, 99):.1f} us")


if __name__ == "__main__":
    main()
