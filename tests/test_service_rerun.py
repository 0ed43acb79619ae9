"""Rerun logging: a short estimator run logged to an .rrd file and read back with RrdReader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import seconds_to_ns
from adaptnav.io.rerun.blueprint import build_blueprint, save_blueprint
from adaptnav.io.rerun.log import RerunLogger, band
from adaptnav.types import Code, Estimate, Event, ParamReport, SensorSample, Truth

T0 = 1_765_000_000.123456789  # an epoch time: float seconds carry it to about 0.2 µs only
N_STEPS = 120
DT = 0.1


def _log_run(path: Path, batch_rows: int = 2048) -> dict[str, list]:
    """Feed a two-axis vehicle with a position and a velocity sensor through the engine and log it all."""
    rng = np.random.default_rng(7)
    engine = Engine()
    logger = RerunLogger("test-run", axes={"v1": ["along", "cross"]}, batch_rows=batch_rows).save(path)
    run: dict[str, list] = {"samples": [], "estimates": [], "events": [], "params": [], "truth": []}
    for i in range(N_STEPS):
        t = T0 + i * DT
        truth = Truth(t, (50.0 * (t - T0), -3.0 * (t - T0)), (50.0, -3.0))
        logger.log_truth("v1", truth)
        run["truth"].append(truth)
        samples = [
            ("gps", SensorSample(t, "position", tuple(p + 10.0 * rng.normal() for p in truth.position))),
            (
                "log",
                SensorSample(t + DT / 2, "velocity", tuple(v + 0.5 * rng.normal() for v in truth.velocity)),
            ),
        ]
        for sensor, sample in samples:
            outputs = engine.feed("v1", sensor, sample)
            assert any(isinstance(out, Estimate) for out in outputs)
            logger.log_sample("v1", sensor, sample)
            logger.log_outputs(outputs)
            run["samples"].append((sensor, sample))
            run["estimates"] += [out for out in outputs if isinstance(out, Estimate)]
            run["events"] += [out for out in outputs if isinstance(out, Event)]
            run["params"] += [out for out in outputs if isinstance(out, ParamReport)]
    rejected = engine.reject("v1", "gps", None, Code.NOT_JSON, "not JSON")
    logger.log_outputs(rejected)
    run["events"] += rejected
    logger.close()
    return run


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list]]:
    path = tmp_path_factory.mktemp("rerun") / "run.rrd"
    return path, _log_run(path)


def _frame(path: Path, contents: str) -> pd.DataFrame:
    store = RrdReader(path).store()
    return store.stream().collect().reader(index="seq", contents=contents).to_pandas()


def _rows(df: pd.DataFrame, column: str) -> list[np.ndarray]:
    return [cell for cell in df[column] if cell is not None and not (np.isscalar(cell) and pd.isna(cell))]


def test_recording_and_blueprint_are_in_the_file(logged: tuple[Path, dict[str, list]]) -> None:
    path, _ = logged
    reader = RrdReader(path)
    assert [(r.application_id, r.recording_id) for r in reader.recordings()] == [("adaptnav", "test-run")]
    assert [b.application_id for b in reader.blueprints()] == ["adaptnav"]


def _drawn(estimates: list[Estimate]) -> list[Estimate]:
    """The estimates the logger draws: those whose coordinate is determined."""
    return [e for e in estimates if e.mode != "initializing"]


def test_row_counts(logged: tuple[Path, dict[str, list]]) -> None:
    path, run = logged
    assert len(run["estimates"]) == 2 * N_STEPS
    n_estimates = len(_drawn(run["estimates"]))
    assert 2 * N_STEPS - 5 < n_estimates < 2 * N_STEPS  # the first few, still initializing, are not drawn
    df = _frame(path, "/v1/**")
    for axis in ("along", "cross"):
        assert len(_rows(df, f"/v1/{axis}/position/estimate:Scalars:scalars")) == n_estimates
        assert len(_rows(df, f"/v1/{axis}/velocity/estimate:Scalars:scalars")) == n_estimates
        assert len(_rows(df, f"/v1/{axis}/variance/position:Scalars:scalars")) == n_estimates
        assert len(_rows(df, f"/v1/{axis}/position/gps:Scalars:scalars")) == N_STEPS
        assert len(_rows(df, f"/v1/{axis}/velocity/log:Scalars:scalars")) == N_STEPS
        assert len(_rows(df, f"/v1/{axis}/position/truth:Scalars:scalars")) == N_STEPS
    params = np.array(_rows(df, "/v1/params/gps/sigma2:Scalars:scalars"))
    assert len(run["params"]) >= 1
    reported = [(p.sensors["gps"]["sigma2"].value, p.sensors["gps"]["sigma2"].se) for p in run["params"]]
    np.testing.assert_allclose(params, [(v - 2 * se, v, v + 2 * se) for v, se in reported])
    texts = [cell[0] for cell in _rows(df, "/v1/events:TextLog:text")]
    assert len(texts) == len(run["events"])
    assert texts[-1] == "input_rejected gps: not JSON"
    levels = [cell[0] for cell in _rows(df, "/v1/events:TextLog:level")]
    assert levels[-1] == "WARN"
    assert levels[0] == "INFO"  # sensor_joined


def test_band_brackets_the_estimate_by_two_predicted_sigmas(logged: tuple[Path, dict[str, list]]) -> None:
    path, run = logged
    df = _frame(path, "/v1/along/**")
    bands = np.array(_rows(df, "/v1/along/position/estimate:Scalars:scalars"))
    variances = np.array([cell[0] for cell in _rows(df, "/v1/along/variance/position:Scalars:scalars")])
    lower, centre, upper = bands.T
    assert np.all(lower < centre) and np.all(centre < upper)
    np.testing.assert_allclose(upper - centre, 2.0 * np.sqrt(variances), rtol=1e-12)
    np.testing.assert_allclose(centre - lower, 2.0 * np.sqrt(variances), rtol=1e-12)
    np.testing.assert_array_equal(centre, [e.position[0] for e in _drawn(run["estimates"])])
    np.testing.assert_array_equal(variances, [e.var_position[0] for e in _drawn(run["estimates"])])


def test_sensor_time_keeps_nanoseconds(logged: tuple[Path, dict[str, list]]) -> None:
    path, run = logged
    store = RrdReader(path).store()
    df = store.stream().collect().reader(index="sensor_time", contents="/v1/along/position/gps").to_pandas()
    times = df["sensor_time"].to_numpy().astype("datetime64[ns]").astype(np.int64)
    expected = [seconds_to_ns(s.t) for sensor, s in run["samples"] if sensor == "gps"]
    assert abs(int(times[0]) - 1_765_000_000_123_456_789) < 240  # the float64 spacing at this epoch
    np.testing.assert_array_equal(times, expected)


def test_batch_size_changes_nothing_but_the_chunking(tmp_path: Path) -> None:
    small, large = tmp_path / "small.rrd", tmp_path / "large.rrd"
    run = _log_run(small, batch_rows=7)
    _log_run(large, batch_rows=100_000)
    column = "/v1/cross/position/estimate:Scalars:scalars"
    a = np.array(_rows(_frame(small, "/v1/cross/**"), column))
    b = np.array(_rows(_frame(large, "/v1/cross/**"), column))
    assert a.shape == (len(_drawn(run["estimates"])), 3)
    np.testing.assert_array_equal(a, b)
    assert RrdReader(small).store().summary().count("/v1/cross/position/estimate rows=") > 10


def test_a_time_beyond_nanosecond_range_is_skipped_not_fatal(tmp_path: Path) -> None:
    path = tmp_path / "odd.rrd"
    logger = RerunLogger("odd").save(path)
    for t in (-5.0, 1e30, 7.0):
        logger.log_estimate(Estimate("v1", t, 0, (1.0,), (0.0,), (4.0,), (1.0,), ("p",), "normal"))
        logger.log_event(Event("v1", t, "alarm", "p", "odd time"))
    logger.close()
    assert logger.skipped == 2
    df = _frame(path, "/v1/**")
    assert len(_rows(df, "/v1/axis0/position/estimate:Scalars:scalars")) == 2
    times = df["sensor_time"].to_numpy().astype("datetime64[ns]").astype(np.int64)
    assert sorted(set(times.tolist())) == [-5_000_000_000, 7_000_000_000]


def test_band_of_zero_and_negative_variance() -> None:
    np.testing.assert_array_equal(band(3.0, 4.0), [-1.0, 3.0, 7.0])
    np.testing.assert_array_equal(band(3.0, 0.0), [3.0, 3.0, 3.0])
    np.testing.assert_array_equal(band(3.0, -1e-18), [3.0, 3.0, 3.0])  # round-off below zero: no NaN
    np.testing.assert_array_equal(band([1.0, 2.0], [1.0, 9.0]), [[-1.0, 1.0, 3.0], [-4.0, 2.0, 8.0]])


def test_blueprint_lays_out_every_vehicle_and_axis(tmp_path: Path) -> None:
    blueprint = build_blueprint(["v1", "v2"], {"v1": ["along", "cross"], "v2": ["x"]})
    assert isinstance(blueprint, rrb.Blueprint)
    path = save_blueprint(tmp_path / "adaptnav.rbl", ["v1", "v2"], ["along", "cross"])
    reader = RrdReader(path)
    assert [b.application_id for b in reader.blueprints()] == ["adaptnav"]
    df = reader.store(store=reader.blueprints()[0]).stream().collect().reader(index="blueprint").to_pandas()
    origins = {
        cell[0]
        for column in df.columns
        if column.endswith("ViewBlueprint:space_origin")
        for cell in df[column]
        if cell is not None
    }
    expected = {
        origin
        for v in ("v1", "v2")
        for origin in (
            f"/{v}/along/position",
            f"/{v}/along/velocity",
            f"/{v}/cross/position",
            f"/{v}/cross/velocity",
            f"/{v}",
            f"/{v}/params",
            f"/{v}/events",
        )
    }
    assert origins == expected
    queries = {
        tuple(cell)
        for column in df.columns
        if column.endswith("ViewContents:query")
        for cell in df[column]
        if cell is not None
    }
    assert ("+ /v2/along/variance/**", "+ /v2/cross/variance/**") in queries
    with pytest.raises(ValueError, match="vehicle"):
        build_blueprint([], ["x"])
    with pytest.raises(ValueError, match="axis"):
        build_blueprint(["v1"], [])
