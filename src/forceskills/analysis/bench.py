"""``forceskills bench``: timing figures (a benchmark, never a test).

* ``single_arm``: one full controller cycle on the YuMi's right arm (7 joints,
  6 task variables, joint limits, one robust force bound active), driven on
  the kinematic plant against a spring surface;
* ``dual_arm``: one full cycle of the dual-arm relative task (14 joints,
  6 components of the right TCP relative to the left one, joint limits),
  tracking a moving relative target;
* ``mink_single_arm``: ``mink.solve_ik`` with one frame task, configuration
  and velocity limits, on the same right-arm model (the YuMi MJCF with the
  left arm and the fingers removed), in the same run;
* ``ratio_dual_arm_to_mink``: dual-arm median over mink median (and
  ``ratio_single_arm_to_mink``; ``..._p5``: the same on the 5th percentiles, the
  figure least moved by this machine's noise). The three benchmarks run
  interleaved, in ``ROUNDS`` rounds of ``n / ROUNDS`` cycles each, so a burst of
  load on the machine falls on all three alike, not on one;
* ``pipette``: the real-time factor of a full ``pipette`` run on the MuJoCo
  cell (target: 10; the scene's set-up and the report included), the control
  loop's own factor (``real_time_factor_loop``, ``setup_and_report_s`` the rest),
  and the loop's wall time per control cycle split into MuJoCo's physics steps,
  the cell's own Python (servo loop, observer, estimator) and the rest
  (controller, executor, the run's recorder).
"""

from __future__ import annotations

import argparse
import gc
import math
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from forceskills.scenarios.registry import cycle_stats

#: the cycle benchmarks run interleaved in this many rounds: 50 cycles (about 10 ms) per chunk, so a
#: disturbance of this host longer than a few tens of milliseconds falls on all three alike (with 10
#: rounds of 500 one run's median ratio came out 1.15 against a 5th-percentile ratio of 0.92)
ROUNDS = 100


class _CycleBench:
    """One benchmark's cycles, run in chunks (:func:`run_interleaved`): ``cycle(k)`` runs cycle k and
    returns the duration of its timed part (s); ``failed()`` is True when its last cycle failed."""

    def __init__(self, cycle: Callable[[int], float], warmup: int = 200) -> None:
        self.cycle = cycle
        self.warmup = warmup
        self.k = 0
        self.times: list[float] = []

    def warm(self) -> None:
        for _ in range(self.warmup):
            self.cycle(self.k)
            self.k += 1

    def run(self, n: int) -> None:
        for _ in range(n):
            self.times.append(self.cycle(self.k))
            self.k += 1

    def stats(self) -> dict[str, Any]:
        times = np.asarray(self.times)
        st = cycle_stats(times)
        st["p5"] = float(np.percentile(times, 5) * 1e6)
        return {"cycle_us": st, "cycles": int(times.size)}


def run_interleaved(benches: list[_CycleBench], n: int, rounds: int = ROUNDS) -> None:
    """``n`` timed cycles of each benchmark, alternating in ``rounds`` chunks, the collector off."""
    for b in benches:
        b.warm()
    chunk = [n // rounds + (1 if r < n % rounds else 0) for r in range(rounds)]
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for c in chunk:
            for b in benches:
                b.run(c)
    finally:
        if gc_was:
            gc.enable()


def _controller_bench(cell: Any, ctrl: Any, before: Callable[[int], None] | None = None
                      ) -> tuple[_CycleBench, list[int]]:
    """A controller benchmark on a kinematic cell: only ``ctrl.step`` is timed (the plant's read and
    write are not). Returns the benchmark and a one-element failure counter."""
    fails = [0]

    def cycle(k: int) -> float:
        if before is not None:
            before(k)
        q, v, mu = cell.read()
        t0 = time.perf_counter()
        res = ctrl.step(q, v, mu)
        dt = time.perf_counter() - t0
        fails[0] += not res.ok
        cell.write(res.q_next, res.v_next)
        return dt

    return _CycleBench(cycle), fails


def single_arm_setup() -> tuple[Any, Any, Any]:
    """The single-arm benchmark's set-up, shared by the cycle, memory and allocation figures: the
    YuMi right arm on the kinematic plant, five axes held and z moving at 4 mm/s into a 1450 N/m
    spring under a force bound [0.2, 0.5] N. Returns (robot, controller, cell)."""
    from forceskills.control import AxisCommand, ForceBound, Limits, Mode, ReactiveForceController
    from forceskills.scenarios.cells import make_kinematic_cell
    from forceskills.scenarios.controller_scenarios import START_POSE, _right_arm_start
    from forceskills.sim.kinematic import SpringContact

    robot, task, q0 = _right_arm_start()
    ctrl = ReactiveForceController(robot, [task])
    z = ctrl.axis("tcp.z")
    fb = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=-1, gamma=0.05, noise=0.03)
    ctrl.set_command(z, AxisCommand(Mode.V, -0.004, force_bound=fb, limits=Limits(0.05, 0.5, 10.0)))
    cell = make_kinematic_cell(ctrl, q0, contacts=[SpringContact(z, START_POSE[2] - 1e-3, 1450.0, direction=-1)],
                               force_noise=0.01, noise_bound=0.03).cell
    return robot, ctrl, cell


def single_arm_bench() -> tuple[_CycleBench, Callable[[], dict[str, Any]]]:
    """The single-arm cycle benchmark and the function that reports it."""
    robot, ctrl, cell = single_arm_setup()
    # time only the controller (its task evaluation included): read/write of the kinematic plant are outside
    bench, fails = _controller_bench(cell, ctrl)

    def report() -> dict[str, Any]:
        out = bench.stats()
        out["qp_failures"] = fails[0]
        out["joints"], out["task_variables"], out["force_bounds"] = robot.nq, ctrl.m, 1
        return out

    return bench, report


def _alone(made: tuple[_CycleBench, Callable[[], dict[str, Any]]], n: int) -> dict[str, Any]:
    """One benchmark run on its own (n cycles after its warm-up), its report."""
    bench, report = made
    run_interleaved([bench], n)
    return report()


def bench_single_arm(n: int) -> dict[str, Any]:
    return _alone(single_arm_bench(), n)


def dual_arm_setup(ts: float | None = None) -> tuple[Any, Any, Any]:
    """The dual-arm benchmark's set-up (the cycle figures and the 1 kHz loop): the relative task of
    the YuMi's two TCPs (14 joints), the left TCP at (0.4, 0.1, 0.2) pointing down, the right one
    20 cm to its right; ``ts`` the controller's period (its default when None). Returns (robot,
    controller, cell), the tasks evaluated at the start."""
    from forceskills.control import ReactiveForceController
    from forceskills.robots.ik import solve_task_ik
    from forceskills.robots.loader import load_robot
    from forceskills.scenarios.cells import make_kinematic_cell
    from forceskills.tasks.pose import COMPONENTS, PoseTask

    robot = load_robot("yumi")
    rel = PoseTask(robot, "tcp_right", "tcp_left", COMPONENTS, name="rel")
    left = PoseTask(robot, "tcp_left", None, COMPONENTS)
    right = PoseTask(robot, "tcp_right", None, COMPONENTS)
    q = np.zeros(14)
    q[:7] = [-0.5, -1.2, 1.0, 0.3, 0.0, 0.8, 0.0]
    q[7:] = [0.5, -1.2, -1.0, 0.3, 0.0, 0.8, 0.0]
    q = solve_task_ik(left, np.array([0.40, 0.10, 0.20, math.pi, 0.0, 0.0]), q)
    q = solve_task_ik(right, np.array([0.40, -0.10, 0.20, math.pi, 0.0, 0.0]), q)
    ctrl = ReactiveForceController(robot, [rel]) if ts is None else ReactiveForceController(robot, [rel], ts=ts)
    cell = make_kinematic_cell(ctrl, q).cell
    ctrl.evaluate_tasks(q, np.zeros(14))
    return robot, ctrl, cell


def dual_arm_bench() -> tuple[_CycleBench, Callable[[], dict[str, Any]]]:
    """The dual-arm cycle benchmark and the function that reports it."""
    from forceskills.control import AxisCommand, Mode
    from forceskills.tasks.pose import COMPONENTS

    robot, ctrl, cell = dual_arm_setup()
    x0 = ctrl.x.copy()
    period = 500

    def before(k: int) -> None:
        if k % period == 0:  # a new relative target every 2 s: the generator and the QP stay busy
            s = 1.0 if (k // period) % 2 == 0 else -1.0
            for i, c in enumerate(COMPONENTS):
                off = s * (0.03 if i < 3 else 0.1)
                ctrl.set_command(f"rel.{c}", AxisCommand(Mode.P, float(x0[i] + off)))

    bench, fails = _controller_bench(cell, ctrl, before)

    def report() -> dict[str, Any]:
        out = bench.stats()
        out["qp_failures"] = fails[0]
        out["joints"], out["task_variables"] = robot.nq, ctrl.m
        return out

    return bench, report


def bench_dual_arm(n: int) -> dict[str, Any]:
    return _alone(dual_arm_bench(), n)


def right_arm_mjcf_model() -> Any:
    """The YuMi MJCF with the left arm and the fingers removed: 7 joints."""
    import mujoco

    from forceskills.robots.loader import DATA_DIR

    spec = mujoco.MjSpec.from_file(str(DATA_DIR / "yumi.xml"))
    spec.delete(spec.body("yumi_link_1_l"))
    for name in ("gripper_r_finger", "gripper_r_finger_m"):
        b = spec.body(name)
        if b is not None:
            spec.delete(b)
    return spec.compile()


def mink_bench() -> tuple[_CycleBench, Callable[[], dict[str, Any]]] | None:
    """mink's single-arm IK benchmark and the function that reports it (None without mink)."""
    try:
        import mink
    except ImportError:
        return None
    model = right_arm_mjcf_model()
    cfg = mink.Configuration(model)
    q0 = np.array([1.59687074, 0.08307337, -2.4816213, 0.5296906, -0.0581884, 0.02593536, -0.28135367])
    cfg.update(q0[: model.nq])
    task = mink.FrameTask("tcp_right", "site", position_cost=1.0, orientation_cost=1.0)
    T0 = cfg.get_transform_frame_to_world("tcp_right", "site")
    task.set_target(T0)
    vmax = {model.joint(i).name: 3.0 for i in range(model.njnt)}
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, vmax)]
    dt = 0.004

    def cycle(k: int) -> float:
        t0 = time.perf_counter()
        if k % 500 == 0:  # move the target like the dual-arm benchmark does
            s = 0.03 if (k // 500) % 2 == 0 else -0.03
            task.set_target(T0.multiply(mink.SE3.from_translation(np.array([s, s, s]))))
        vel = mink.solve_ik(cfg, [task], dt, solver="daqp", limits=limits)
        cfg.integrate_inplace(vel, dt)
        return time.perf_counter() - t0

    bench = _CycleBench(cycle)

    def report() -> dict[str, Any]:
        out = bench.stats()
        out["joints"] = int(model.nq)
        return out

    return bench, report


_NO_MINK = {"skipped": "mink is not installed (pip install 'forceskills[bench]')"}


def bench_mink(n: int) -> dict[str, Any]:
    made = mink_bench()
    return dict(_NO_MINK) if made is None else _alone(made, n)


def run_bench(n: int = 5000) -> dict[str, Any]:
    from forceskills.provenance import software

    report: dict[str, Any] = {"machine": {"python": platform.python_version(), "processor": platform.machine()},
                              "software": software()}
    print(f"benchmarking {n} cycles each (single arm, dual arm, mink; interleaved in {ROUNDS} rounds)...",
          flush=True)
    made = [("single_arm", single_arm_bench()), ("dual_arm", dual_arm_bench())]
    m = mink_bench()
    if m is not None:
        made.append(("mink_single_arm", m))
    run_interleaved([b for _, (b, _) in made], n)
    for key, (_, rep) in made:
        report[key] = rep()
    if m is None:
        report["mink_single_arm"] = dict(_NO_MINK)
    else:
        for stat, suffix in (("median", ""), ("p5", "_p5")):
            mink = report["mink_single_arm"]["cycle_us"][stat]
            for arm in ("dual_arm", "single_arm"):
                report[f"ratio_{arm}_to_mink{suffix}"] = report[arm]["cycle_us"][stat] / mink
    return report


def _print_taken(r: dict[str, Any], what: str, steal: str) -> None:
    """What took the CPU from ``what`` (``CpuTaken``'s figures), when anything did."""
    if r.get("host_steal_ms") or r.get("involuntary_switches"):
        print(f"  taken from {what}: {r['host_steal_ms']:.0f} ms by the hypervisor ({steal}), "
              f"{r['involuntary_switches']} involuntary switches in this guest")


def _print(report: dict[str, Any]) -> None:
    print(f"{'':<18} {'p5':>9} {'median':>9} {'p99':>9} {'p99.9':>9} {'max':>9}   (us per cycle)")
    for key in ("single_arm", "dual_arm", "mink_single_arm"):
        r = report.get(key, {})
        if "cycle_us" not in r:
            print(f"{key:<18} {r.get('skipped', 'n/a')}")
            continue
        c = r["cycle_us"]
        print(f"{key:<18} {c.get('p5', math.nan):9.1f} {c['median']:9.1f} {c['p99']:9.1f} {c['p999']:9.1f} "
              f"{c['max']:9.1f}")
    for arm in ("dual_arm", "single_arm"):
        key = f"ratio_{arm}_to_mink"
        if key in report:
            ratio = report[key]
            p5 = report.get(key + "_p5", math.nan)
            print(f"ratio {arm} / mink median: {ratio:.2f} (target < 1.0: {'met' if ratio < 1 else 'NOT met'}); "
                  f"on the 5th percentiles {p5:.2f}")
    loop = report.get("loop_1khz")
    if loop:
        for case in ("idle", "loaded"):
            r = loop[case]
            ok = r["p999_us"] < 1000 and r["overrun_fraction"] < 1e-3
            print(f"loop_1khz {case:<6} ({loop['seconds']:.0f} s{', 1 CPU burner' if case == 'loaded' else ''}): "
                  f"median {r['median_us']:.0f} us, p99 {r['p99_us']:.0f}, p99.9 {r['p999_us']:.0f}, "
                  f"max {r['max_us']:.0f}, overruns {100 * r['overrun_fraction']:.3f} % (target p99.9 < 1000 us, "
                  f"overruns < 0.1 %: {'met' if ok else 'NOT met'})"
                  f"{'; ' + str(r['realtime']) if r['realtime'] else ''}")
            _print_taken(r, "the loop", "steal")
    mem = report.get("memory")
    if mem:
        g = mem["rss_growth_mb"]
        print(f"memory: RSS {mem['rss_start_mb']:.1f} -> {mem['rss_end_mb']:.1f} MB over {mem['cycles']} cycles "
              f"(growth {g:+.2f} MB; target < 5 MB: {'met' if g < 5 else 'NOT met'})")
    for key, val in report.items():
        if key == "pipette" and "real_time_factor" in val:
            rtf = val["real_time_factor"]
            print(f"pipette: real-time factor {rtf:.2f} ({val['sim_time_s']:.1f} s simulated in "
                  f"{val['wall_time_s']:.1f} s; target >= {val['target_real_time_factor']:.0f}: "
                  f"{'met' if rtf >= val['target_real_time_factor'] else 'NOT met'})")
            b = val.get("breakdown_us_per_cycle")
            if val.get("real_time_factor_loop"):
                print(f"  the control loop alone: real-time factor {val['real_time_factor_loop']:.2f} (scene set-up "
                      f"and report {val['setup_and_report_s']:.1f} s of the run)")
            if b:
                print(f"  per control cycle of the loop ({val['cycles']} cycles): {b['total']:.0f} us = physics "
                      f"(mj_step x "
                      f"{val['physics_steps'] // max(1, val['cycles'])}) {b['physics_mj_step']:.0f} + cell Python "
                      f"{b['cell_python']:.0f} + controller/executor/recorder {b['controller_executor_recorder']:.0f};"
                      f" physics alone bounds the factor at {val['real_time_factor_bound_by_physics']:.1f}")
            _print_taken(val, "the run", "steal, all CPUs")
            st = val.get("physics_us_per_step")
            if st:
                rest = st["step"] - st["collision"] - st["constraint_solver"]
                print(f"  one mj_step {st['step']:.1f} us: collision {st['collision']:.1f} (broad phase "
                      f"{st['broad_phase']:.1f}, narrow {st['narrow_phase']:.1f}), constraint solver "
                      f"{st['constraint_solver']:.1f}, the rest {rest:.1f}")
        elif key.startswith(("pipette", "campaign")):
            print(f"{key}: {val}")


def _cmd_bench(args: argparse.Namespace) -> int:
    from forceskills.analysis.bench_loop import bench_loop_1khz, bench_memory
    from forceskills.errors import ConfigError
    from forceskills.runtime.realtime import RealtimeOptions
    from forceskills.scenarios.outputs import check_path
    from forceskills.scenarios.registry import report_json

    if args.cycles < 100:
        raise ConfigError("--cycles must be at least 100")
    if not (args.loop_seconds >= 0 and math.isfinite(args.loop_seconds)):
        raise ConfigError("--loop-seconds must be >= 0")
    if args.memory_cycles < 0:
        raise ConfigError("--memory-cycles must be >= 0")
    if args.pipette_runs < 0:
        raise ConfigError("--pipette-runs must be >= 0")
    rt = RealtimeOptions(cpu=args.cpu, priority=args.priority)
    if args.report:  # checked before minutes of benchmarks, not when their report is written
        check_path("--report", args.report, (".json",))
    report: dict[str, Any] = {}
    part = "the controller cycles"
    try:
        report.update(run_bench(args.cycles))
        if args.loop_seconds > 0:
            part = "the 1 kHz loop"
            print(f"  1 kHz loop, {args.loop_seconds:g} s idle and {args.loop_seconds:g} s under a CPU burner...",
                  flush=True)
            report["loop_1khz"] = bench_loop_1khz(args.loop_seconds, rt)
        if args.memory_cycles > 0:
            part = "the memory run"
            print(f"  memory over {args.memory_cycles} cycles...", flush=True)
            report["memory"] = bench_memory(args.memory_cycles)
        for name, extra in EXTRA_BENCHES:
            part = name
            report.update(extra(args))
    except KeyboardInterrupt:  # what finished is kept: printed and, with --report, written
        report["interrupted_during"] = part
    _print(report)
    if args.report:
        Path(args.report).write_text(report_json(report))  # strict JSON, as every report: NaN is null
        print(f"report written to {args.report}")
    if "interrupted_during" in report:
        print(f"forceskills: bench interrupted during {part}; "
              f"{'the report holds' if args.report else 'above is'} what finished before it", file=sys.stderr)
        return 130
    return 0


#: further benchmarks contributed by other modules, in the order they run: (what it is, as
#: "interrupted during ..." says it; a function that returns report keys)
EXTRA_BENCHES: list[tuple[str, Callable[[argparse.Namespace], dict[str, Any]]]] = []


def register(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("bench", help="timing benchmarks: controller cycle (single and dual arm) against mink")
    b.add_argument("--cycles", type=int, default=5000, help="timed cycles per benchmark (default 5000)")
    b.add_argument("--report", metavar="FILE.json", help="write the JSON report")
    b.add_argument("--pipette-runs", type=int, default=1, metavar="N",
                   help="full pipette runs for the real-time factor (median reported; default 1; 0 skips them)")
    b.add_argument("--loop-seconds", type=float, default=20.0, metavar="S",
                   help="length of each 1 kHz loop run, idle and loaded (default 20; 0 skips it)")
    b.add_argument("--memory-cycles", type=int, default=200_000, metavar="N",
                   help="cycles of the memory run (default 200000; 0 skips it)")
    b.add_argument("--cpu", type=int, default=None, help="pin the 1 kHz loop to this core (docs/realtime.md)")
    b.add_argument("--priority", type=int, default=None,
                   help="run the 1 kHz loop at this SCHED_FIFO priority, 1-99 (needs the right; docs/realtime.md)")
    b.set_defaults(func=_cmd_bench)

from forceskills.analysis.campaign.throughput import bench_campaign as _bench_campaign  # noqa: E402

EXTRA_BENCHES.append(("the campaign throughput", _bench_campaign))


def bench_pipette(args: argparse.Namespace) -> dict[str, Any]:
    """Real-time factor of full ``pipette`` runs (simulated over wall seconds, one
    process, median of ``--pipette-runs``) and where the wall time goes: MuJoCo's
    physics steps (its own timer), the rest of the cell's read()/write() (servo
    loop, measurement, observer, wrench estimate), and everything else per
    cycle (controller, executor, the run's recorder with the true wrench)."""
    from forceskills.runtime.realtime import CpuTaken
    from forceskills.scenarios import run_scenario

    n = int(getattr(args, "pipette_runs", 1))
    if n <= 0:
        return {}
    runs: list[dict[str, Any]] = []
    for k in range(n):
        print(f"  pipette run {k + 1}/{n} for the real-time factor...", flush=True)
        t0, taken0 = time.perf_counter(), CpuTaken.now()
        rep = run_scenario("pipette", {})
        wall, taken = time.perf_counter() - t0, CpuTaken.now().since(taken0)
        timing = rep.get("cell_timing") or {}
        physics = timing.get("physics_s") if timing.get("physics_steps") else None
        steps = int(timing.get("physics_steps", 0))
        cycles = int(rep["controller"]["cycles"])
        sim = float(rep["sim_time_s"])
        run: dict[str, Any] = {"real_time_factor": sim / wall, "sim_time_s": sim, "wall_time_s": wall,
                               "assembled": rep["metrics"].get("assembled"), "cycles": cycles,
                               "controller_cycle_us": rep["controller"]["cycle_us"],
                               # the host's steal over all this guest's CPUs: the run is not pinned
                               **taken}
        if physics is not None:
            cell_wall = float(timing["cell_s"])
            loop = float(timing["run_s"])  # the control loop: the set-up and the report are outside
            run["setup_and_report_s"] = wall - loop
            run["real_time_factor_loop"] = sim / loop if loop > 0 else None
            run["breakdown_us_per_cycle"] = {  # over the control loop
                "physics_mj_step": 1e6 * physics / cycles,
                "cell_python": 1e6 * (cell_wall - physics) / cycles,
                "controller_executor_recorder": 1e6 * (loop - cell_wall) / cycles,
                "total": 1e6 * loop / cycles,
            }
            run["physics_steps"] = steps
            run["mj_step_us"] = 1e6 * physics / steps if steps else None
            run["physics_us_per_step"] = timing.get("physics_us_per_step")  # MuJoCo's stages of a step
            run["real_time_factor_bound_by_physics"] = sim / physics if physics > 0 else None
        runs.append(run)
    rtf = [r["real_time_factor"] for r in runs]
    median = runs[int(np.argsort(rtf)[len(rtf) // 2])]
    out = dict(median)
    out["target_real_time_factor"] = 10.0
    if n > 1:
        out["real_time_factor_runs"] = rtf
    return {"pipette": out}


EXTRA_BENCHES.insert(0, ("the pipette runs", bench_pipette))
