"""Optimal structure of a sensor set: the book's regions (ch. 9-10) against the Riccati optimum."""

from __future__ import annotations

import math

import pytest

from adaptnav.models import GyroDriftParams, MotionParams, SensorParams
from adaptnav.synthesis import analyze, book_closed_form

AIRCRAFT = MotionParams(C2=100.0, beta=1e-3)
POS = SensorParams(kind="position", sigma2=1e6)


def velocity(sigma2: float) -> SensorParams:
    return SensorParams(kind="velocity", sigma2=sigma2)


def test_region_1_uses_both_meters_invariantly() -> None:
    """§9.3 region 1 (sigma2 = 1): both meters, invariant; dropping the velocity meter costs
    alpha_2 = 5.4 in rms (the book's 5.5, (9.43)); the position meter is the best single sensor."""
    a = analyze(AIRCRAFT, {"pos": POS, "dop": velocity(1.0)})
    assert a.used == ("dop", "pos") and a.invariant and a.invariance_residual < 0.01
    assert a.book is not None and a.book.name.endswith("region 1") and a.book_uses == ("dop", "pos")
    assert a.book_gap == pytest.approx(1.0, abs=1e-4)
    drop = a.drop_loss("dop")
    assert drop is not None and drop.loss == pytest.approx(math.sqrt(28923.69 / 999.99), rel=1e-5)
    assert math.isinf(a.drop_loss("pos").loss)  # type: ignore[union-attr]
    assert a.best_single.sensors == ("pos",)


def test_region_2_drops_the_velocity_meter() -> None:
    """§9.3 region 2 (sigma2 = 100): the velocity meter is not used; the optimum is not invariant and
    only 1.6% (rms) better than the position meter alone (28042 vs 28924 m^2)."""
    a = analyze(AIRCRAFT, {"pos": POS, "dop": velocity(1e4)})
    assert a.used == ("pos",) and not a.invariant
    assert a.book is not None and a.book_uses == ("pos",) and not a.book.invariant
    assert a.drop_loss("dop").loss == pytest.approx(math.sqrt(28923.69 / 28042.1), rel=1e-4)  # type: ignore[union-attr]


def test_region_boundary_loss_of_the_best_of_two() -> None:
    """Theory ch09-12 §1.3: at sigma2 = 29, where sigma1 sigma2 ~ D_pos, using the better of the
    invariant pair (D = sigma1 sigma2) and the position meter alone loses about 16% rms."""
    a = analyze(AIRCRAFT, {"pos": POS, "dop": velocity(29.0**2)})
    best_of_two = min(1e3 * 29.0, a.drop_loss("dop").D_s)  # type: ignore[union-attr]
    assert math.sqrt(best_of_two / a.optimum.D_s) == pytest.approx(1.16, abs=0.01)
    assert a.used == ("dop", "pos")  # the exact optimum still uses both


def test_position_astro_region_3_uses_the_ins_only() -> None:
    """§10.1 region 3 (Omega^2 sigma1 > (2 beta)^1/2 C): the position meter adds nothing."""
    a = analyze(AIRCRAFT, {"pos": SensorParams(kind="position", sigma2=1e14),
                           "ins": SensorParams(kind="acceleration", sigma2=1e-6)})
    assert a.used == ("ins",) and a.book_uses == ("ins",)
    assert a.drop_loss("pos").loss == pytest.approx(1.0, abs=1e-3)  # type: ignore[union-attr]


def test_position_astro_region_2_is_invariant_and_uses_both() -> None:
    a = analyze(AIRCRAFT, {"pos": POS, "ins": SensorParams(kind="acceleration", sigma2=1e-6)})
    assert a.used == ("ins", "pos") and a.invariant and a.book is not None and a.book.invariant
    assert a.book_gap == pytest.approx(806.0 / 769.8, rel=1e-3)


def test_position_and_level_accelerometer_is_invariant() -> None:
    """§4.3 case (b) (4.44)-(4.45): accelerometer noise below the signal everywhere: both meters,
    invariant, D = sqrt(2) sigma3^(1/2) sigma1^(3/2) (theory ch01-04 oracle 11)."""
    a = analyze(AIRCRAFT, {"pos": POS, "acc": SensorParams(kind="acceleration", sigma2=1e-4, Omega=0.0)})
    assert a.book is not None and a.book.invariant and a.book_uses == ("acc", "pos")
    assert a.book.D_s == pytest.approx(math.sqrt(2.0 * 0.01) * 1e3**1.5)
    assert a.book_gap == pytest.approx(1.0, abs=1e-3)
    assert a.invariant and a.used == ("acc", "pos")


def test_two_position_meters_case_1_uses_the_better_meter() -> None:
    """§10.4 case 1: the meter with the smaller white noise and the smaller slow error alone."""
    sensors = {"a": SensorParams(kind="position", sigma2=1e6, B2=9e4, gamma=1e-3),
               "b": SensorParams(kind="position", sigma2=9e4, B2=900.0, gamma=1e-3)}
    a = analyze(AIRCRAFT, sensors)
    assert a.book_uses == ("b",) and a.used == ("b",) and not a.invariant
    assert a.book_gap == pytest.approx(5814.2 / 5496.0, rel=1e-3)


def test_three_sensors_have_no_book_form_but_a_ranked_list_of_alternatives() -> None:
    sensors = {"pos": POS, "dop": velocity(1.0), "ins": SensorParams(kind="acceleration", sigma2=1e-6)}
    a = analyze(AIRCRAFT, sensors)
    assert a.book is None and a.book_uses == () and a.book_gap is None
    assert len(a.alternatives) == 6
    losses = [alt.loss for alt in a.alternatives]
    assert losses == sorted(losses) and all(x >= 1.0 for x in losses)
    assert a.alternatives[0].sensors == ("dop", "ins")  # 650 m^2: the Doppler-damped INS
    assert a.alternatives[0].D_s == pytest.approx(649.66, rel=1e-4)


def test_book_closed_form_dispatch() -> None:
    form, uses = book_closed_form(AIRCRAFT, {"x": velocity(1.0)})
    assert form is not None and form.name == "velocity meter" and uses == ("x",)
    gyro = SensorParams(kind="acceleration", sigma2=1e-14, gyro=GyroDriftParams(B2=1e-6, gamma=1e-2))
    form, uses = book_closed_form(MotionParams(beta=1e-4),
                                  {"p": SensorParams(kind="position", sigma2=0.01), "g": gyro})
    assert form is not None and form.name.endswith("region 1") and uses == ("g", "p")
    sa = MotionParams(kind="stationary_acceleration", A2=1.0, alpha=1e-3)
    form, _ = book_closed_form(sa, {"p": POS})
    assert form is not None and form.equations.startswith("(7.16)")
    assert book_closed_form(MotionParams(kind="mixed", A2=1.0), {"p": POS}) == (None, ())
    mixed_bias = {"a": POS.replace(B2=100.0),
                  "b": SensorParams(kind="position", sigma2=1e4, B2=100.0, gamma=1e-3)}
    assert book_closed_form(AIRCRAFT, mixed_bias) == (None, ())


def test_gyro_inertial_alone_has_no_bounded_position_error() -> None:
    """§10.2: a gyro-INS cannot give a bounded steady error (its drift integrates)."""
    gyro = SensorParams(kind="acceleration", sigma2=1e-14, gyro=GyroDriftParams(B2=1e-6, gamma=1e-2))
    a = analyze(MotionParams(beta=1e-4), {"g": gyro})
    assert math.isinf(a.optimum.D_s) and a.book is None


def test_no_sensors_is_an_error() -> None:
    with pytest.raises(ValueError, match="no sensors"):
        analyze(AIRCRAFT, {})
