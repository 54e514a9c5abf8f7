"""Selection of the admittance parameters M and D by the Jury criterion (Appendix A).

The paper studies a 1-DoF peg-orientation loop: a Kelvin-Voigt environment
(A.1) ``µ_k = −K·θ_k − D_env·θ̇_k`` (``θ_hole = 0``), an admittance filter
(A.2)-(A.3) with acceleration ``a_k = (µ_k − D·Δθ̇_k)/M``, a trajectory
generator (A.6) with ``θ̇_trg = 0`` and references realised exactly (A.4).
It states (A.7): ``D > K·Ts − D_env`` and ``M > 3/8·K·Ts²``.

Two loops are modelled here, both with state ``x_k = (θ_k, θ̇_k, Δθ̇_k)``
(the components of (A.5) that the loops need; ``Δθ_k`` is not a state of
either, see ``docs/admittance.md``):

``"implementation"`` (this controller, (15), (33d-e), (35))
    The generator is re-seeded each cycle from the measured position and from
    the measured velocity *minus* the admittance velocity, so with
    ``θ̇_trg = 0`` it gives ``θ_gen_{k+1} = θ_k``, ``θ̇_gen_{k+1} = 0``; the
    admittance adds only its increment (15), and the double integrator (34)
    realises the reference exactly::

        θ_{k+1}  = θ_k + Ts·Δθ̇_k + ½·Ts²·a_k
        θ̇_{k+1}  = Δθ̇_k + Ts·a_k
        Δθ̇_{k+1} = θ̇_{k+1} − θ̇_gen_{k+1} = θ̇_{k+1}          (35)

    Stable iff ``½·K·Ts < D + D_env < 2·M/Ts``.

``"paper"`` (the reading of Appendix A that reproduces (A.7))
    The generator (A.6) is re-seeded from the full measured state,
    ``θ_gen_{k+1} = θ_k + ½·Ts·θ̇_k`` and ``θ̇_gen_{k+1} = 0``; the admittance
    adds only its increment and ``Δθ̇`` evolves by (A.3)::

        θ_{k+1}  = θ_k + ½·Ts·θ̇_k + Ts·Δθ̇_k + ½·Ts²·a_k
        θ̇_{k+1}  = Δθ̇_k + Ts·a_k
        Δθ̇_{k+1} = Δθ̇_k + Ts·a_k

    Stable iff ``K·Ts < D + D_env < 2·M/Ts + ¼·K·Ts``: the lower bound and the
    resulting ``M > 3/8·K·Ts²`` are (A.7); the upper bound is omitted there.

In both loops ``θ̇_{k+1} = Δθ̇_{k+1}``, so the 3×3 matrix has two equal rows
and its characteristic polynomial is ``z·(z² + a₁·z + a₀)``; the zero root is
harmless and the Jury test is run on the full cubic. The closed forms are
derived in ``docs/admittance.md`` and checked against the numeric Jury test
by :func:`stability_region` and by the tests.

Units: SI, linear (N/m, N·s/m, kg) or rotational (N·m/rad, N·m·s/rad,
kg·m²/rad) alike; the loop is the same.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from forceskills.errors import ConfigError

Loop = Literal["implementation", "paper"]
LOOPS: tuple[Loop, ...] = ("implementation", "paper")

__all__ = [
    "LOOPS",
    "Loop",
    "StabilityRegion",
    "characteristic_polynomial",
    "closed_loop_matrix",
    "format_report",
    "is_stable",
    "jury_stable",
    "register",
    "spectral_radius",
    "stability_region",
    "tune_report",
]


# --------------------------------------------------------------------------- Jury criterion


def jury_stable(coeffs: Sequence[float] | np.ndarray) -> bool:
    """Whether all roots of a real polynomial lie strictly inside the unit circle.

    The Jury stability criterion, by its table (no root finding).
    ``coeffs`` are in numpy order, highest power first:
    ``P(z) = c[0]·zⁿ + c[1]·zⁿ⁻¹ + … + c[n]``. Exact leading zeros are
    dropped (they do not change the polynomial), and exact trailing zeros too
    (they are roots at ``z = 0``, inside the circle). The sign is normalised so
    that the leading coefficient is positive.

    With ``a_0 … a_n`` the coefficients in ascending powers (``a_n > 0``), the
    polynomial is stable iff

    1. ``P(1) > 0``,
    2. ``(−1)ⁿ·P(−1) > 0``,
    3. ``|a_0| < a_n``,
    4. for each further row of the Jury table down to the row of three
       elements, ``|r_0| > |r_m|`` (first against last element),

    where each row is built from the one above (``r`` of length ``m + 1``) as
    ``s_k = r_0·r_k − r_m·r_{m−k}``, ``k = 0 … m−1`` (the 2×2 determinants of
    the table). Each row is rescaled by a positive factor, which leaves every
    condition unchanged and keeps the numbers of order one. A condition met
    with equality means a root on the circle (or a singular table), hence
    *not* strictly stable: the function returns ``False``.

    Raises:
        ValueError: if the polynomial is identically zero or not finite.
    """
    c = np.asarray(coeffs, dtype=float).ravel()
    if c.size == 0 or not np.all(np.isfinite(c)):
        raise ValueError("polynomial coefficients must be finite and non-empty")
    nz = np.flatnonzero(c)
    if nz.size == 0:
        raise ValueError("the zero polynomial has no well-defined roots")
    c = c[nz[0] : nz[-1] + 1]  # strip exact leading zeros and exact zero roots
    if c[0] < 0:
        c = -c
    n = c.size - 1
    if n == 0:
        return True  # a non-zero constant: no roots at all
    a = c[::-1] / np.max(np.abs(c))  # ascending powers a_0 … a_n
    p_one = float(np.sum(a))
    p_minus_one = float(np.sum(a * (-1.0) ** np.arange(n + 1)))
    if not (p_one > 0.0 and (-1.0) ** n * p_minus_one > 0.0 and abs(a[0]) < a[n]):
        return False
    row = a
    while row.size > 3:
        m = row.size - 1
        row = row[0] * row[:m] - row[m] * row[m:0:-1]
        scale = np.max(np.abs(row))
        if scale == 0.0:
            return False
        row = row / scale
        if not abs(row[0]) > abs(row[-1]):
            return False
    return True


# --------------------------------------------------------------------------- the closed loops


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _non_negative(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ConfigError(f"{name} must be a non-negative finite number, got {value!r}")
    return v


def _check_loop(loop: str) -> Loop:
    if loop not in LOOPS:
        raise ConfigError(f"unknown loop {loop!r}; expected one of {', '.join(LOOPS)}")
    return loop  # type: ignore[return-value]


def closed_loop_matrix(
    mass: float,
    damping: float,
    stiffness: float,
    ts: float,
    env_damping: float = 0.0,
    loop: Loop = "implementation",
) -> np.ndarray:
    """The 3×3 closed-loop matrix ``A`` of ``x_{k+1} = A·x_k``, ``x = (θ, θ̇, Δθ̇)``.

    Built from (A.1) (environment, ``θ_hole = 0``), (A.2)-(A.3) / (15)
    (admittance increment), (A.4) (exact realisation of the reference) and
    the generator of the chosen ``loop`` (see the module docstring):
    ``"implementation"`` seeds it with ``(θ_k, 0)``, ``"paper"`` with
    ``(θ_k + ½·Ts·θ̇_k, 0)`` as in (A.6).

    Raises:
        ConfigError: for a non-positive mass, damping, stiffness or sample
            time, a negative environment damping, or an unknown loop.
    """
    m = _positive("mass", mass)
    d = _positive("damping", damping)
    k = _positive("stiffness", stiffness)
    t = _positive("ts", ts)
    de = _non_negative("env_damping", env_damping)
    loop = _check_loop(loop)
    # filter acceleration a_k = (µ_k − D·Δθ̇_k)/M = g · x_k, with µ_k from (A.1)
    g = np.array([-k / m, -de / m, -d / m])
    # what the generator contributes to θ_{k+1}: θ_k (ours) or θ_k + ½·Ts·θ̇_k (A.6)
    gen = np.array([1.0, 0.0, 0.0]) if loop == "implementation" else np.array([1.0, 0.5 * t, 0.0])
    e_dv = np.array([0.0, 0.0, 1.0])
    row_theta = gen + t * e_dv + 0.5 * t * t * g  # θ_gen + Ts·Δθ̇ + ½·Ts²·a
    row_vel = e_dv + t * g  # θ̇_gen (= 0) + Δθ̇ + Ts·a
    # Δθ̇_{k+1}: re-measured by (35) (achieved minus generator velocity) in ours,
    # propagated by (A.3) in the paper's loop; both equal row_vel here.
    row_dv = row_vel.copy()
    return np.vstack([row_theta, row_vel, row_dv])


def characteristic_polynomial(
    mass: float,
    damping: float,
    stiffness: float,
    ts: float,
    env_damping: float = 0.0,
    loop: Loop = "implementation",
) -> np.ndarray:
    """Coefficients (highest power first, monic) of ``det(z·I − A)`` for :func:`closed_loop_matrix`.

    The cubic carries the zero root of the repeated velocity row; it is kept.
    """
    return np.real(np.poly(closed_loop_matrix(mass, damping, stiffness, ts, env_damping, loop)))


def is_stable(
    mass: float,
    damping: float,
    stiffness: float,
    ts: float,
    env_damping: float = 0.0,
    loop: Loop = "implementation",
) -> bool:
    """Whether the chosen closed loop is asymptotically stable, by :func:`jury_stable`."""
    return jury_stable(characteristic_polynomial(mass, damping, stiffness, ts, env_damping, loop))


def spectral_radius(
    mass: float,
    damping: float,
    stiffness: float,
    ts: float,
    env_damping: float = 0.0,
    loop: Loop = "implementation",
) -> float:
    """Largest eigenvalue modulus of the closed loop (information only; the verdict is Jury's)."""
    a = closed_loop_matrix(mass, damping, stiffness, ts, env_damping, loop)
    return float(np.max(np.abs(np.linalg.eigvals(a))))


# --------------------------------------------------------------------------- closed-form regions


class StabilityRegion(dict[str, Any]):
    """The stable set of one loop in the (M, D) plane, as a dict plus two methods.

    Keys:
        ``loop``, ``stiffness``, ``ts``, ``env_damping``: the inputs;
        ``D_min``: lower bound on D (exclusive), floored at 0 because the filter
            damping must be positive;
        ``D_max_over_M`` and ``D_max_offset``: the upper bound is
            ``D < D_max_over_M·M + D_max_offset`` (``D_max_over_M = 2/Ts``);
        ``M_min``: the mass above which some positive D is stable, i.e. where
            ``(D_min, d_max(M))`` is non-empty;
        ``condition``: the closed form in words.
    """

    def d_max(self, mass: float) -> float:
        """Upper bound on D (exclusive) at this mass."""
        return float(self["D_max_over_M"] * _positive("mass", mass) + self["D_max_offset"])

    def contains(self, mass: float, damping: float) -> bool:
        """Whether ``(M, D)`` lies strictly inside the closed-form region."""
        return bool(self["D_min"] < _positive("damping", damping) < self.d_max(mass))


def _closed_form(stiffness: float, ts: float, env_damping: float, loop: Loop) -> StabilityRegion:
    k, t, de = stiffness, ts, env_damping
    if loop == "implementation":
        sum_min, offset, cond = 0.5 * k * t, 0.0, "½·K·Ts < D + D_env < 2·M/Ts"
    else:
        sum_min, offset, cond = k * t, 0.25 * k * t, "K·Ts < D + D_env < 2·M/Ts + ¼·K·Ts"
    d_min = max(0.0, sum_min - de)
    slope = 2.0 / t
    # non-empty (D_min, slope·M + offset − D_env)  ⟺  M > (D_min + D_env − offset)·Ts/2
    m_min = (d_min + de - offset) / slope
    return StabilityRegion(
        loop=loop,
        stiffness=k,
        ts=t,
        env_damping=de,
        D_min=d_min,
        D_max_over_M=slope,
        D_max_offset=offset - de,
        M_min=m_min,
        condition=cond,
    )


def _cross_check(region: StabilityRegion, rel: float = 1e-3) -> None:
    """Probe the numeric Jury test just inside and just outside every closed-form boundary."""
    k, t, de, loop = region["stiffness"], region["ts"], region["env_damping"], region["loop"]
    d_min, m_min = region["D_min"], region["M_min"]
    probes: list[tuple[float, float, bool]] = []
    m_ref = 4.0 * m_min
    d_hi = region.d_max(m_ref)
    width = d_hi - d_min
    if d_min > 0.0:
        probes += [(m_ref, d_min + rel * width, True), (m_ref, d_min - rel * width, False)]
    else:
        probes.append((m_ref, rel * width, True))
    probes += [(m_ref, d_hi - rel * width, True), (m_ref, d_hi + rel * width, False)]
    for m, expect in ((m_min * (1.0 + rel), True), (m_min * (1.0 - rel), False)):
        lo, hi = d_min, region.d_max(m)
        d = 0.5 * (lo + hi)
        if d > 0.0:
            probes.append((m, d, expect))
    for m, d, expect in probes:
        if is_stable(m, d, k, t, de, loop) != expect:
            raise RuntimeError(
                f"closed-form {loop} region disagrees with the Jury test at M={m:g}, D={d:g} "
                f"(K={k:g}, Ts={t:g}, D_env={de:g})"
            )


def stability_region(
    stiffness: float,
    ts: float,
    env_damping: float = 0.0,
    loop: Loop = "implementation",
    *,
    check: bool = True,
) -> StabilityRegion:
    """Closed-form stable region of the chosen loop, cross-checked by the Jury test.

    ``"implementation"``: ``½·K·Ts < D + D_env < 2·M/Ts``, so
    ``D_min = max(0, ½·K·Ts − D_env)``, ``D_max(M) = 2·M/Ts − D_env`` and
    ``M_min = ½·Ts·max(½·K·Ts, D_env)`` (``= ¼·K·Ts²`` when ``D_env ≤ ½·K·Ts``).

    ``"paper"``: ``K·Ts < D + D_env < 2·M/Ts + ¼·K·Ts``, so
    ``D_min = max(0, K·Ts − D_env)`` (A.7), ``D_max(M) = 2·M/Ts + ¼·K·Ts − D_env``
    and ``M_min = ½·Ts·(max(K·Ts, D_env) − ¼·K·Ts)`` (``= 3/8·K·Ts²`` of (A.7)
    when ``D_env ≤ K·Ts``).

    With ``check`` (the default) the bounds are probed by :func:`is_stable` at
    points 0.1 % inside and outside each boundary; a disagreement raises
    ``RuntimeError`` (it would be a bug, not a user error).
    """
    k = _positive("stiffness", stiffness)
    t = _positive("ts", ts)
    de = _non_negative("env_damping", env_damping)
    region = _closed_form(k, t, de, _check_loop(loop))
    if check:
        _cross_check(region)
    return region


def tune_report(
    stiffness: float,
    ts: float,
    env_damping: float = 0.0,
    mass: float | None = None,
    damping: float | None = None,
) -> dict[str, float | bool]:
    """The admittance bounds of this implementation beside the paper's (A.7).

    Always: ``D_min``, ``M_min``, ``D_max_over_M`` (this implementation's loop,
    see :func:`stability_region`) and ``paper_D_min = K·Ts − D_env``,
    ``paper_M_min = 3/8·K·Ts²`` (the formulas (A.7) as printed, not floored).
    With ``mass``: ``D_max`` (ours, ``2·M/Ts − D_env``) and ``paper_D_max``
    (the paper loop's upper bound ``2·M/Ts + ¼·K·Ts − D_env``, absent from
    (A.7)). With ``mass`` and ``damping``: ``stable`` and ``paper_stable``,
    each the Jury verdict on that loop.

    Raises:
        ConfigError: for non-positive stiffness, ts, mass or damping, negative
            env damping, or a damping given without a mass.
    """
    k = _positive("stiffness", stiffness)
    t = _positive("ts", ts)
    de = _non_negative("env_damping", env_damping)
    if damping is not None and mass is None:
        raise ConfigError("a damping was given without a mass; give both (or only the mass)")
    ours = stability_region(k, t, de, "implementation")
    paper = stability_region(k, t, de, "paper")
    out: dict[str, float | bool] = {
        "D_min": ours["D_min"],
        "M_min": ours["M_min"],
        "D_max_over_M": ours["D_max_over_M"],
        "paper_D_min": k * t - de,
        "paper_M_min": 3.0 / 8.0 * k * t * t,
    }
    if mass is not None:
        m = _positive("mass", mass)
        out["D_max"] = ours.d_max(m)
        out["paper_D_max"] = paper.d_max(m)
        if damping is not None:
            d = _positive("damping", damping)
            out["stable"] = is_stable(m, d, k, t, de, "implementation")
            out["paper_stable"] = is_stable(m, d, k, t, de, "paper")
    return out


# --------------------------------------------------------------------------- CLI


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def format_report(
    report: dict[str, float | bool],
    stiffness: float,
    ts: float,
    env_damping: float,
    mass: float | None,
    damping: float | None,
) -> str:
    """A readable table of :func:`tune_report`'s result: ours beside the paper's (A.7)."""
    lines = [
        "Admittance stability region, 1-DoF loop of Appendix A (Jury criterion)",
        f"  K_env = {_fmt(stiffness)}, Ts = {_fmt(ts)} s, D_env = {_fmt(env_damping)}"
        + (f", M = {_fmt(mass)}, D = {_fmt(damping)}" if mass is not None and damping is not None else "")
        + "   (SI: N/m, N·s/m, kg; or N·m/rad, N·m·s/rad, kg·m²/rad)",
        "",
        f"  {'':<22}{'this implementation':<30}{'paper loop (A.7)':<30}",
        f"  {'condition':<22}{'½KTs < D+D_env < 2M/Ts':<30}{'KTs < D+D_env < 2M/Ts + ¼KTs':<30}",
        f"  {'D_min':<22}{_fmt(float(report['D_min'])):<30}{_fmt(float(report['paper_D_min'])):<30}",
    ]
    if mass is not None:
        label = f"D_max at M = {_fmt(mass)}"
        lines.append(
            f"  {label:<22}{_fmt(float(report['D_max'])):<30}"
            f"{_fmt(float(report['paper_D_max'])) + '  (not in (A.7))':<30}"
        )
    else:
        lines.append(f"  {'D_max':<22}{'2M/Ts − D_env':<30}{'2M/Ts + ¼KTs − D_env (not in (A.7))':<30}")
    lines.append(f"  {'M_min':<22}{_fmt(float(report['M_min'])):<30}{_fmt(float(report['paper_M_min'])):<30}")
    if mass is not None and damping is not None:
        rho = spectral_radius(mass, damping, stiffness, ts, env_damping, "implementation")
        rho_p = spectral_radius(mass, damping, stiffness, ts, env_damping, "paper")
        lines.append(f"  {'spectral radius':<22}{_fmt(rho):<30}{_fmt(rho_p):<30}")
        v = "STABLE" if report["stable"] else "UNSTABLE"
        vp = "STABLE" if report["paper_stable"] else "UNSTABLE"
        lines += [f"  {'verdict (Jury)':<22}{v:<30}{vp:<30}", ""]
        lines.append(
            f"Verdict: M = {_fmt(mass)}, D = {_fmt(damping)} is {v.lower()} for this controller's loop"
            f" ({vp.lower()} for the paper's)."
        )
    return "\n".join(line.rstrip() for line in lines)


def _cmd_tune_admittance(args: argparse.Namespace) -> int:
    if (args.mass is None) != (args.damping is None):
        raise ConfigError("--mass and --damping go together: give both or neither")
    if args.report:
        from forceskills.output_paths import check_path

        check_path("--report", args.report, (".json",))  # before the work and the table
    report = tune_report(args.stiffness, args.ts, args.env_damping, args.mass, args.damping)
    print(format_report(report, args.stiffness, args.ts, args.env_damping, args.mass, args.damping))
    if args.report:
        try:
            with open(args.report, "w", encoding="utf-8") as fh:
                json.dump(report, fh, indent=2)
                fh.write("\n")
        except OSError as exc:
            raise ConfigError(f"cannot write the report {args.report!r}: {exc.strerror or exc}") from exc
        print(f"report written to {args.report}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``tune-admittance`` subcommand to the ``forceskills`` CLI."""
    p = sub.add_parser(
        "tune-admittance",
        help="admittance M, D stability bounds (Appendix A, Jury): this controller's beside the paper's (A.7)",
        description=(
            "Stability region of the 1-DoF admittance loop of Appendix A for this controller, "
            "beside the paper's (A.7). See docs/admittance.md."
        ),
    )
    p.add_argument("--stiffness", type=float, required=True, metavar="K", help="environment stiffness K_env")
    p.add_argument("--ts", type=float, required=True, metavar="TS", help="sample time in s (0.004 at 250 Hz)")
    p.add_argument("--env-damping", type=float, default=0.0, metavar="D", help="environment damping D_env")
    p.add_argument("--mass", type=float, default=None, metavar="M", help="admittance mass to check")
    p.add_argument("--damping", type=float, default=None, metavar="D", help="admittance damping to check")
    p.add_argument("--report", default=None, metavar="FILE.json", help="write the bounds as JSON")
    p.set_defaults(func=_cmd_tune_admittance)
