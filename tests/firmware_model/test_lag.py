"""The drives' velocity lag pre-compensated in the loop (firmware_model.lag)."""

from __future__ import annotations

import math

import pytest

from firmware_model.errors import ParameterError
from firmware_model.lag import LagCompensator, lag_share
from firmware_model.latency import EstimatorConfig


def first_order_period(w0: float, c: float, tau: float, T: float, n: int = 20000) -> tuple[float, float]:
    """A first-order drive over one period, integrated finely: (rotation, end speed)."""
    h = T / n
    w, turned = w0, 0.0
    a = math.exp(-h / tau)
    for _ in range(n):
        w_next = c + (w - c) * a
        # exact integral of the exponential over the sub-step
        turned += c * h + (w - c) * tau * (1.0 - a)
        w = w_next
    return turned, w


@pytest.mark.parametrize("T", [0.01, 0.05, 0.2])
def test_each_period_turns_the_wheel_by_exactly_what_the_law_asked(T: float) -> None:
    tau = 0.01
    comp = LagCompensator(tau, T)
    w_true = 0.0
    for want in (3.0, 7.5, 7.5, -2.0, 0.0, 11.0):
        c, _ = comp.command(want, want)
        assert comp.mean(c, c)[0] == pytest.approx(want, abs=1e-12)
        turned, w_true = first_order_period(w_true, c, tau, T)
        assert turned == pytest.approx(T * want, abs=1e-9)
        comp.advance(c, c)
        assert comp.wheels[0] == pytest.approx(w_true, abs=1e-9)   # the model keeps up with the drive


def test_lag_share_is_the_start_speeds_weight_in_the_periods_mean() -> None:
    assert lag_share(0.01, 0.05) == pytest.approx(0.2 * (1.0 - math.exp(-5.0)))
    assert lag_share(0.0, 0.05) == 0.0
    comp = LagCompensator(0.01, 0.05)
    comp.advance(math.nan, 1.0)        # a bad command is taken as zero, the model stays finite
    assert all(math.isfinite(w) for w in comp.wheels)


@pytest.mark.parametrize("bad", [0.0, -0.01, 2.0, math.nan, "fast"])
def test_a_bad_actuator_lag_is_refused_naming_the_key(bad: object) -> None:
    with pytest.raises(ParameterError, match="actuator_lag_s"):
        EstimatorConfig(actuator_lag_s=bad)  # type: ignore[arg-type]
    assert EstimatorConfig(actuator_lag_s=0.01).actuator_lag_s == 0.01
    assert EstimatorConfig().actuator_lag_s is None
