"""Admittance parameter selection (Appendix A): Jury test, both closed loops, regions, CLI."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from forceskills.analysis.admittance_tuning import (
    LOOPS,
    characteristic_polynomial,
    closed_loop_matrix,
    is_stable,
    jury_stable,
    stability_region,
    tune_report,
)
from forceskills.cli import main
from forceskills.errors import ConfigError

# --------------------------------------------------------------------------- Jury vs numpy.roots


def _roots_stable(coeffs: list[float]) -> tuple[bool, float]:
    r = np.roots(coeffs)
    rho = float(np.max(np.abs(r))) if r.size else 0.0
    return rho < 1.0, rho


@settings(max_examples=400, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=2, max_size=6))
def test_jury_matches_roots_random_coefficients(coeffs: list[float]) -> None:
    assume(abs(coeffs[0]) > 1e-3)  # degree len-1, between 1 and 5
    expected, rho = _roots_stable(coeffs)
    assume(abs(rho - 1.0) > 1e-6)  # root finding is not an oracle on the circle
    assert jury_stable(coeffs) == expected


@settings(max_examples=400, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.0, 1.6), st.floats(0.0, math.pi), st.booleans()),
        min_size=1,
        max_size=5,
    ),
    st.floats(0.1, 10.0),
)
def test_jury_matches_roots_from_roots(spec: list[tuple[float, float, bool]], lead: float) -> None:
    """Polynomials built from chosen roots (real, or complex-conjugate pairs), degree 1-5."""
    roots: list[complex] = []
    for radius, angle, pair in spec:
        if pair and len(roots) + 2 <= 5:
            roots += [radius * np.exp(1j * angle), radius * np.exp(-1j * angle)]
        elif len(roots) + 1 <= 5:
            roots.append(radius if angle < math.pi / 2 else -radius)
    moduli = np.abs(roots)
    assume(np.all(np.abs(moduli - 1.0) > 1e-3))
    coeffs = list(lead * np.real(np.poly(roots)))
    assert jury_stable(coeffs) == bool(np.all(moduli < 1.0))
    assert jury_stable([-c for c in coeffs]) == bool(np.all(moduli < 1.0))


@pytest.mark.parametrize(
    ("coeffs", "expected"),
    [
        ([1.0, -0.5], True),
        ([1.0, -1.0], False),  # root at 1
        ([1.0, 1.0], False),  # root at -1
        ([1.0, 0.0, 1.0], False),  # ±j on the circle
        ([1.0, 0.0, 0.25], True),
        ([1.0, -0.5, 0.0, 0.0], True),  # zero roots are inside
        ([0.0, 0.0, 1.0, -0.5], True),  # leading zeros ignored
        ([-2.0, 1.0], True),  # negative leading coefficient
        ([1.0, 0.0, 0.0, 0.0, 0.0, 1.01], False),
        ([1.0, 0.0, 0.0, 0.0, 0.0, 0.99], True),
        ([3.0], True),  # a constant has no roots
        ([1.0, -1.5, 0.5], False),  # roots 1 and 0.5
    ],
)
def test_jury_edge_cases(coeffs: list[float], expected: bool) -> None:
    assert jury_stable(coeffs) is expected


def test_jury_rejects_zero_and_nonfinite() -> None:
    with pytest.raises(ValueError):
        jury_stable([0.0, 0.0])
    with pytest.raises(ValueError):
        jury_stable([1.0, float("nan")])


# --------------------------------------------------------------------------- the loops' equations


def _step(x: np.ndarray, m: float, d: float, k: float, ts: float, de: float, loop: str) -> np.ndarray:
    """One cycle written from the loop equations, independent of closed_loop_matrix."""
    theta, vel, dvel = x
    mu = -k * theta - de * vel  # (A.1), θ_hole = 0
    acc = (mu - d * dvel) / m  # (A.2)
    if loop == "implementation":
        theta_gen, vel_gen = theta, 0.0  # re-seeded from θ_k and θ̇_k − Δθ̇_k, θ̇_trg = 0
    else:
        theta_gen, vel_gen = theta + 0.5 * ts * vel, 0.0  # (A.6) on the full measured state
    theta_ref = theta_gen + ts * dvel + 0.5 * ts**2 * acc  # (33d): increment only
    vel_ref = vel_gen + dvel + ts * acc  # (33e)
    theta1, vel1 = theta_ref, vel_ref  # (A.4): realised exactly
    dvel1 = vel1 - vel_gen if loop == "implementation" else dvel + ts * acc  # (35) / (A.3)
    return np.array([theta1, vel1, dvel1])


@pytest.mark.parametrize("loop", LOOPS)
def test_matrix_matches_equations(loop: str) -> None:
    rng = np.random.default_rng(0)
    m, d, k, ts, de = 0.3, 12.0, 900.0, 0.004, 0.7
    a = closed_loop_matrix(m, d, k, ts, de, loop)  # type: ignore[arg-type]
    for _ in range(5):
        x = rng.normal(size=3)
        np.testing.assert_allclose(a @ x, _step(x, m, d, k, ts, de, loop), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("loop", LOOPS)
def test_characteristic_polynomial_closed_form(loop: str) -> None:
    """det(zI − A) = z·(z² + a₁z + a₀) with the coefficients of docs/admittance.md."""
    m, d, k, ts, de = 0.5, 40.0, 1450.0, 0.004, 1.5
    c = (d + de) / m
    kk = k / m
    a1 = -2.0 + 0.5 * ts**2 * kk + ts * c
    a0 = 1.0 - ts * c + (0.5 if loop == "implementation" else 1.0) * ts**2 * kk
    p = characteristic_polynomial(m, d, k, ts, de, loop)  # type: ignore[arg-type]
    np.testing.assert_allclose(p, [1.0, a1, a0, 0.0], atol=1e-12)


# --------------------------------------------------------------------------- numeric regions by bisection


def _bisect(pred: Callable[[float], bool], lo: float, hi: float) -> float:
    """Boundary between pred(lo) and pred(hi), which must differ."""
    p_lo = pred(lo)
    assert p_lo != pred(hi), "bracket does not straddle a boundary"
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if pred(mid) == p_lo:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-14 * abs(hi):
            break
    return 0.5 * (lo + hi)


def _numeric_d_bounds(m: float, k: float, ts: float, de: float, loop: str) -> tuple[float | None, float]:
    """Lower (None if every small positive D is stable) and upper bound on D at mass m, by Jury."""
    stable: Callable[[float], bool] = lambda d: is_stable(m, d, k, ts, de, loop)  # noqa: E731
    inside = next(d for d in np.geomspace(1e-9, 1e6, 600) if stable(float(d)))
    outside_hi = next(d for d in np.geomspace(inside, 1e9, 600) if not stable(float(d)))
    d_hi = _bisect(stable, float(inside), float(outside_hi))
    d_lo = None if stable(1e-9) else _bisect(stable, 1e-9, float(inside))
    return d_lo, d_hi


CASES = [
    (k, ts, frac * k * ts)
    for k, ts, frac in itertools.product([50.0, 1450.0, 1.0e4], [0.001, 0.004, 0.01], [0.0, 0.2, 0.45])
]


@pytest.mark.parametrize(("k", "ts", "de"), CASES)
@pytest.mark.parametrize("loop", LOOPS)
def test_d_bounds_match_closed_form(loop: str, k: float, ts: float, de: float) -> None:
    region = stability_region(k, ts, de, loop)  # type: ignore[arg-type]
    for m in (1.5 * region["M_min"], 10.0 * region["M_min"], 0.5):
        d_lo, d_hi = _numeric_d_bounds(m, k, ts, de, loop)
        assert d_lo is not None
        assert d_lo == pytest.approx(region["D_min"], rel=1e-7)
        assert d_hi == pytest.approx(region.d_max(m), rel=1e-7)
    s_lo = 0.5 * k * ts if loop == "implementation" else k * ts
    offset = 0.0 if loop == "implementation" else 0.25 * k * ts
    assert region["D_min"] == pytest.approx(s_lo - de)
    assert region.d_max(0.5) == pytest.approx(2 * 0.5 / ts + offset - de)
    assert region["D_max_over_M"] == pytest.approx(2.0 / ts)


@pytest.mark.parametrize(("k", "ts", "de"), CASES)
@pytest.mark.parametrize("loop", LOOPS)
def test_m_bounds_match_closed_form(loop: str, k: float, ts: float, de: float) -> None:
    region = stability_region(k, ts, de, loop)  # type: ignore[arg-type]
    # at a fixed damping inside the D range, the smallest stable mass is where d_max(M) = D
    for d in (1.5 * region["D_min"], 4.0 * region["D_min"]):
        pred: Callable[[float], bool] = lambda m, d=d: is_stable(m, d, k, ts, de, loop)  # noqa: E731
        m_lo = _bisect(pred, 1e-9, 1e3)
        expected = (d - region["D_max_offset"]) / region["D_max_over_M"]
        assert m_lo == pytest.approx(expected, rel=1e-7)
    # M_min: the numeric lower D bound, taken at a large mass, then the smallest mass stable there
    d_lo, _ = _numeric_d_bounds(1.0, k, ts, de, loop)
    assert d_lo is not None
    d_star = d_lo * (1.0 + 1e-9)
    m_min = _bisect(lambda m: is_stable(m, d_star, k, ts, de, loop), 1e-9, 1.0)
    assert m_min == pytest.approx(region["M_min"], rel=1e-6)
    # and just below M_min no damping at all is stable
    m_below = region["M_min"] * (1.0 - 1e-4)
    assert not any(is_stable(m_below, float(d), k, ts, de, loop) for d in np.geomspace(1e-6, 1e6, 600))


@pytest.mark.parametrize(("k", "ts", "de"), CASES)
def test_paper_loop_reproduces_a7(k: float, ts: float, de: float) -> None:
    """(A.7): D > K_env·Ts − D_env and M > 3/8·K_env·Ts², from the paper loop's Jury test alone."""
    d_lo, _ = _numeric_d_bounds(1.0, k, ts, de, "paper")
    assert d_lo == pytest.approx(k * ts - de, rel=1e-7)
    d_star = d_lo * (1.0 + 1e-9)
    m_min = _bisect(lambda m: is_stable(m, d_star, k, ts, de, "paper"), 1e-9, 1.0)
    assert m_min == pytest.approx(3.0 / 8.0 * k * ts**2, rel=1e-6)
    report = tune_report(k, ts, de)
    assert report["paper_D_min"] == pytest.approx(k * ts - de)
    assert report["paper_M_min"] == pytest.approx(3.0 / 8.0 * k * ts**2)
    # the implementation loop's own bounds
    assert report["D_min"] == pytest.approx(0.5 * k * ts - de)
    assert report["M_min"] == pytest.approx(0.25 * k * ts**2)


@pytest.mark.parametrize("loop", LOOPS)
def test_large_env_damping_floors_d_min(loop: str) -> None:
    """D_env above the lower bound on D + D_env: every small positive D is stable; M_min follows."""
    k, ts = 1450.0, 0.004
    de = 3.0 * k * ts
    region = stability_region(k, ts, de, loop)  # type: ignore[arg-type]
    assert region["D_min"] == 0.0
    offset = 0.0 if loop == "implementation" else 0.25 * k * ts
    assert region["M_min"] == pytest.approx(0.5 * ts * (de - offset))
    m = 2.0 * region["M_min"]
    d_lo, d_hi = _numeric_d_bounds(m, k, ts, de, loop)
    assert d_lo is None
    assert d_hi == pytest.approx(region.d_max(m), rel=1e-7)
    assert not any(
        is_stable(region["M_min"] * 0.999, float(d), k, ts, de, loop) for d in np.geomspace(1e-6, 1e3, 500)
    )


# --------------------------------------------------------------------------- time simulation


def _simulate_gain(a: np.ndarray, steps: int = 20000) -> float:
    """‖x_N‖/‖x_0‖ by iterating x_{k+1} = A·x_k (stopping early once clearly decayed or grown)."""
    x0 = np.array([0.01, 0.0, 0.0])  # a 0.01 misalignment at rest
    x = x0.copy()
    for _ in range(steps):
        x = a @ x
        n = float(np.linalg.norm(x))
        if n > 1e6 or n < 1e-12:
            break
    return float(np.linalg.norm(x) / np.linalg.norm(x0))


@pytest.mark.parametrize("loop", LOOPS)
def test_time_simulation_inside_decays_outside_grows(loop: str) -> None:
    k, ts, de, m = 1450.0, 0.004, 0.5, 0.5
    region = stability_region(k, ts, de, loop)  # type: ignore[arg-type]
    d_lo, d_hi, m_min = region["D_min"], region.d_max(m), region["M_min"]
    inside = [(m, 1.1 * d_lo), (m, 0.9 * d_hi)]
    outside = [(m, 0.9 * d_lo), (m, 1.1 * d_hi)]
    for factor, bucket in ((1.1, inside), (0.9, outside)):
        mm = factor * m_min
        bucket.append((mm, 0.5 * (d_lo + region.d_max(mm))))
    for mm, d in inside:
        assert region.contains(mm, d)
        assert _simulate_gain(closed_loop_matrix(mm, d, k, ts, de, loop)) < 1e-3, (mm, d)  # type: ignore[arg-type]
    for mm, d in outside:
        assert not region.contains(mm, d)
        assert _simulate_gain(closed_loop_matrix(mm, d, k, ts, de, loop)) > 1e3, (mm, d)  # type: ignore[arg-type]


def test_simulation_of_equations_between_the_two_lower_bounds() -> None:
    """D in (½·K·Ts, K·Ts): this controller settles, the paper's loop diverges."""
    k, ts, m = 1450.0, 0.004, 0.5
    d = 0.75 * k * ts
    assert is_stable(m, d, k, ts) and not is_stable(m, d, k, ts, loop="paper")
    for loop, settles in (("implementation", True), ("paper", False)):
        x = np.array([0.01, 0.0, 0.0])
        for _ in range(20000):
            x = _step(x, m, d, k, ts, 0.0, loop)
        assert bool(abs(x[0]) < 1e-5) is settles


# --------------------------------------------------------------------------- report and validation


def test_tune_report_keys_and_values() -> None:
    base = {"D_min", "M_min", "D_max_over_M", "paper_D_min", "paper_M_min"}
    assert set(tune_report(1450.0, 0.004)) == base
    assert set(tune_report(1450.0, 0.004, mass=0.5)) == base | {"D_max", "paper_D_max"}
    r = tune_report(1450.0, 0.004, 0.0, 0.5, 40.0)
    assert set(r) == base | {"D_max", "paper_D_max", "stable", "paper_stable"}
    assert r["D_min"] == pytest.approx(2.9)
    assert r["M_min"] == pytest.approx(0.0058)
    assert r["D_max"] == pytest.approx(250.0)
    assert r["D_max_over_M"] == pytest.approx(500.0)
    assert r["paper_D_min"] == pytest.approx(5.8)
    assert r["paper_M_min"] == pytest.approx(0.0087)
    assert r["paper_D_max"] == pytest.approx(251.45)
    assert r["stable"] is True and r["paper_stable"] is True
    unstable = tune_report(1450.0, 0.004, 0.0, 0.5, 300.0)
    assert unstable["stable"] is False and unstable["paper_stable"] is False


@pytest.mark.parametrize(
    "kwargs",
    [
        {"stiffness": 0.0, "ts": 0.004},
        {"stiffness": -1.0, "ts": 0.004},
        {"stiffness": 1450.0, "ts": 0.0},
        {"stiffness": 1450.0, "ts": float("nan")},
        {"stiffness": 1450.0, "ts": 0.004, "env_damping": -0.1},
        {"stiffness": 1450.0, "ts": 0.004, "mass": 0.0},
        {"stiffness": 1450.0, "ts": 0.004, "mass": 0.5, "damping": -1.0},
        {"stiffness": 1450.0, "ts": 0.004, "damping": 10.0},
    ],
)
def test_tune_report_validation(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        tune_report(**kwargs)


def test_matrix_validation() -> None:
    with pytest.raises(ConfigError):
        closed_loop_matrix(0.5, 0.0, 1450.0, 0.004)
    with pytest.raises(ConfigError):
        closed_loop_matrix(0.5, 10.0, 1450.0, 0.004, loop="other")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        stability_region(1450.0, -0.004)


# --------------------------------------------------------------------------- CLI


def test_cli_writes_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tune.json"
    rc = main(
        ["tune-admittance", "--stiffness", "1450", "--ts", "0.004", "--mass", "0.5", "--damping", "40",
         "--report", str(out)]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "this implementation" in text and "(A.7)" in text and "STABLE" in text
    data = json.loads(out.read_text())
    assert set(data) == {
        "D_min", "M_min", "D_max", "D_max_over_M", "paper_D_min", "paper_M_min", "paper_D_max",
        "stable", "paper_stable",
    }
    assert data == tune_report(1450.0, 0.004, 0.0, 0.5, 40.0)


def test_cli_unstable_verdict_still_exit_zero(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["tune-admittance", "--stiffness", "1450", "--ts", "0.004", "--mass", "0.5", "--damping", "4"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "stable for this controller's loop (unstable for the paper's)" in text


def test_cli_without_mass(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    assert main(["tune-admittance", "--stiffness", "1450", "--ts", "0.004", "--env-damping", "1",
                 "--report", str(out)]) == 0
    assert set(json.loads(out.read_text())) == {"D_min", "M_min", "D_max_over_M", "paper_D_min", "paper_M_min"}
    assert "D_min" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--stiffness", "1450", "--ts", "0.004", "--mass", "0.5"], "--mass and --damping"),
        (["--stiffness", "1450", "--ts", "0.004", "--damping", "40"], "--mass and --damping"),
        (["--stiffness", "-5", "--ts", "0.004"], "stiffness"),
        (["--stiffness", "1450", "--ts", "0"], "ts"),
        (["--stiffness", "1450", "--ts", "0.004", "--env-damping", "-1"], "env_damping"),
        (["--stiffness", "1450", "--ts", "0.004", "--mass", "0.5", "--damping", "0"], "damping"),
    ],
)
def test_cli_bad_input(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune-admittance", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("forceskills: error:") and needle in err


@pytest.mark.parametrize(("name", "needle"), [
    ("no/such/dir/r.json", "--report: directory"),
    ("r.txt", "--report: '.txt' is not a known extension"),
    (".", "is a directory, not a file"),
])
def test_cli_unwritable_report(name: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Refused before the work: before, the table was printed and then the report failed (or a .txt took JSON)."""
    bad = tmp_path / name
    assert main(["tune-admittance", "--stiffness", "1450", "--ts", "0.004", "--report", str(bad)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("forceskills: error: ") and needle in err and err.count("\n") == 1, err
    assert not (tmp_path / "r.txt").exists()
