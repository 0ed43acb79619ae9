"""Rerun dashboards: a short estimator run logged to an .rrd file and read back row by row."""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from adaptnav.config import EngineConfig
from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import seconds_to_ns
from adaptnav.io.rerun.blueprint import build_blueprint, save_blueprint
from adaptnav.io.rerun.log import RerunLogger, band, log10_band
from adaptnav.io.rerun.readback import entity_rows
from adaptnav.types import Code, Command, Estimate, Event, ParamReport, ParamValue, SensorSample, Truth

T0 = 1_765_000_000.123456789  # an epoch time: float seconds carry it to about 0.2 µs only
N_STEPS = 120
DT = 0.1
OFF, ON = 60, 90  # the velocity log is switched off by command at step OFF and on again at ON


def _log_run(path: Path, batch_rows: int = 2048) -> dict[str, list]:
    """Feed a two-axis vehicle with a position and a velocity sensor through the engine and log it all."""
    rng = np.random.default_rng(7)
    engine = Engine(EngineConfig(innovations=True))
    logger = RerunLogger("test-run", axes={"v1": ["along", "cross"]}, batch_rows=batch_rows).save(path)
    run: dict[str, list] = {"samples": [], "estimates": [], "events": [], "params": [], "truth": []}

    def take(outputs: list) -> None:
        logger.log_outputs(outputs)
        run["estimates"] += [out for out in outputs if isinstance(out, Estimate)]
        run["events"] += [out for out in outputs if isinstance(out, Event)]
        run["params"] += [out for out in outputs if isinstance(out, ParamReport)]

    for i in range(N_STEPS):
        t = T0 + i * DT
        truth = Truth(t, (50.0 * (t - T0), -3.0 * (t - T0)), (50.0, -3.0))
        logger.log_truth("v1", truth)
        run["truth"].append(truth)
        if i in (OFF, ON):
            take(engine.command("v1", Command("sensor_off" if i == OFF else "sensor_on", "log", t)))
        samples = [
            ("gps", SensorSample(t, "position", tuple(p + 10.0 * rng.normal() for p in truth.position))),
            ("log", SensorSample(t + DT / 2, "velocity", tuple(v + 0.5 * rng.normal() for v in truth.velocity))),
        ]
        for sensor, sample in samples:
            outputs = engine.feed("v1", sensor, sample)
            assert any(isinstance(out, Estimate) for out in outputs)
            logger.log_sample("v1", sensor, sample)
            run["samples"].append((sensor, sample))
            take(outputs)
    take(engine.reject("v1", "gps", None, Code.NOT_JSON, "not JSON"))
    logger.close()
    return run


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list]]:
    path = tmp_path_factory.mktemp("rerun") / "run.rrd"
    return path, _log_run(path)


@pytest.fixture(scope="module")
def rows(logged: tuple[Path, dict[str, list]]) -> dict[str, list]:
    return entity_rows(logged[0])


def _drawn(estimates: list[Estimate]) -> list[Estimate]:
    """The estimates the logger draws: those whose coordinate is determined."""
    return [e for e in estimates if e.mode != "initializing"]


def _values(rows: dict[str, list], entity: str) -> np.ndarray:
    return np.array([r.value for r in rows[entity]], dtype=float)


def test_recording_and_blueprint_are_in_the_file(logged: tuple[Path, dict[str, list]]) -> None:
    path, _ = logged
    reader = RrdReader(path)
    assert [(r.application_id, r.recording_id) for r in reader.recordings()] == [("adaptnav", "test-run")]
    # sent with the vehicle, and again at the end with the position plots' ranges around the whole truth
    assert {b.application_id for b in reader.blueprints()} == {"adaptnav"}


def test_every_sample_estimate_and_truth_has_its_row(logged: tuple[Path, dict[str, list]], rows) -> None:
    _, run = logged
    drawn = _drawn(run["estimates"])
    assert len(run["estimates"]) == 2 * N_STEPS
    assert 2 * N_STEPS - 5 < len(drawn) < 2 * N_STEPS  # the first few, still initializing, are not drawn
    for axis in ("along", "cross"):
        for entity in (f"/v1/{axis}/position/estimate", f"/v1/{axis}/velocity/estimate",
                       f"/v1/variance/{axis}/position", f"/v1/variance/{axis}/velocity"):
            assert len(rows[entity]) == len(drawn), entity
        assert len(rows[f"/v1/{axis}/position/gps"]) == N_STEPS
        assert len(rows[f"/v1/{axis}/velocity/log"]) == N_STEPS
        assert len(rows[f"/v1/{axis}/position/truth"]) == N_STEPS
    assert len(rows["/fleet/sigma/v1"]) == len(drawn)


def test_band_brackets_the_estimate_by_two_predicted_sigmas(logged, rows) -> None:
    _, run = logged
    drawn = _drawn(run["estimates"])
    bands = _values(rows, "/v1/along/position/estimate")
    lower, centre, upper = bands.T
    variances = np.array([e.var_position[0] for e in drawn])
    np.testing.assert_array_equal(centre, [e.position[0] for e in drawn])
    np.testing.assert_allclose(upper - centre, 2.0 * np.sqrt(variances), rtol=1e-12)
    np.testing.assert_allclose(centre - lower, 2.0 * np.sqrt(variances), rtol=1e-12)


def test_variances_are_plotted_as_their_log10(logged, rows) -> None:
    _, run = logged
    drawn = _drawn(run["estimates"])
    for k, axis in enumerate(("along", "cross")):
        for quantity in ("position", "velocity"):
            logged_values = _values(rows, f"/v1/variance/{axis}/{quantity}")[:, 0]
            expected = np.array([getattr(e, f"var_{quantity}")[k] for e in drawn])
            np.testing.assert_allclose(10.0 ** logged_values, expected, rtol=1e-12)
    # the fleet overview: log10 of the largest predicted position sigma of the vehicle
    sigma = _values(rows, "/fleet/sigma/v1")[:, 0]
    np.testing.assert_allclose(10.0 ** sigma, [math.sqrt(max(e.var_position)) for e in drawn], rtol=1e-12)
    # the steady value is decades below the start: a linear axis would have flattened it to the floor
    assert logged_values[0] - logged_values[-1] > 2.0


def test_time_is_seconds_into_the_run_on_a_duration_timeline(logged, rows) -> None:
    path, run = logged
    gps_times = [r.time_ns for r in rows["/v1/along/position/gps"]]
    expected = [seconds_to_ns(s.t) - seconds_to_ns(T0) for sensor, s in run["samples"] if sensor == "gps"]
    assert gps_times == expected  # integer nanoseconds since the first sample: no 1970 dates
    assert gps_times[0] == 0 and abs(gps_times[-1] - (N_STEPS - 1) * DT * 1e9) < 1_000
    chunk_timelines = {tuple(c.timeline_names) for c in RrdReader(path).store().stream() if not c.is_static}
    assert chunk_timelines == {("time",)}


def test_innovations_are_normalised_and_split_by_use(logged, rows) -> None:
    _, run = logged
    for sensor in ("gps", "log"):
        mine = [e for e in _drawn(run["estimates"]) if e.extras and e.extras["innovation_sensor"] == sensor]
        used = [e for e in mine if e.extras["innovation_used"]]
        assert len(used) > 20
        values = _values(rows, f"/v1/along/innovation/{sensor}")[:, 0]
        np.testing.assert_array_equal(values, [e.extras["innovation"][0] for e in used])
        left_out = [e for e in mine if not e.extras["innovation_used"]]
        assert len(rows.get(f"/v1/along/innovation/{sensor}_left_out", [])) == len(left_out)
    guides = _values(rows, "/v1/along/innovation/bounds")
    assert np.all(guides == [-2.0, 2.0])


def test_mode_and_structure_are_logged_as_state_changes(logged) -> None:
    path, run = logged
    states = entity_rows(path, "StateChange:state")
    modes = [r.value[0] for r in states["/v1/mode"]]
    assert modes[0] == "initializing" and "normal" in modes
    assert len(modes) == len(set(itertools.pairwise(modes))) + 1 or len(modes) <= 4  # only changes
    log_lane = [(r.time_ns, r.value[0]) for r in states["/v1/structure/log"]]
    lane = [state for _, state in log_lane]
    assert lane == ["in use", "not used", "in use"]
    off = next(e.t for e in run["estimates"] if "log" not in e.sensors and e.mode != "initializing")
    back = next(e.t for e in run["estimates"] if e.t > off and "log" in e.sensors)
    assert log_lane[1][0] == seconds_to_ns(off) - seconds_to_ns(T0)
    assert log_lane[2][0] == seconds_to_ns(back) - seconds_to_ns(T0)
    assert [r.value[0] for r in states["/v1/structure/gps"]] == ["in use"]


def test_parameters_are_log10_bands_one_plot_per_kind(logged, rows) -> None:
    _, run = logged
    assert run["params"]
    reported = [(p.sensors["gps"]["sigma2"].value, p.sensors["gps"]["sigma2"].se) for p in run["params"]]
    got = _values(rows, "/v1/params/sigma2/gps")
    expected = [[math.log10(v), math.log10(v + 2 * se)] for v, se in reported]
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    lower = _values(rows, "/v1/params/sigma2/gps/minus_2se")[:, 0]  # value - 2 SE, only where it is positive
    expected_lower = [math.log10(v - 2 * se) if v > 2 * se else math.nan for v, se in reported]
    np.testing.assert_allclose(lower, expected_lower, rtol=1e-12)
    kinds = {entity.split("/")[3] for entity in rows if entity.startswith("/v1/params/")}
    assert {"sigma2", "C2", "beta"} <= kinds


def test_events_are_a_text_log_with_levels_and_codes(logged) -> None:
    path, run = logged
    texts = [r.value[0] for r in entity_rows(path, "TextLog:text")["/v1/events"]]
    levels = [r.value[0] for r in entity_rows(path, "TextLog:level")["/v1/events"]]
    assert len(texts) == len(run["events"])
    assert texts[-1].endswith("s  input_rejected gps [not_json]: not JSON") and levels[-1] == "WARN"
    assert texts[0].startswith("0.0 s  ")  # the time leads the text: the viewer's time column is too narrow
    assert levels[0] == "INFO"  # sensor_joined


def test_log10_band_leaves_out_a_lower_end_below_zero() -> None:
    np.testing.assert_allclose(log10_band(100.0, 10.0), np.log10([80.0, 100.0, 120.0]))
    lower, value, upper = log10_band(100.0, 400.0)
    assert np.isnan(lower) and (value, upper) == pytest.approx((2.0, math.log10(900.0)))  # no clamp line
    assert np.isnan(log10_band(-1.0, 0.0)).all()  # not positive: a gap, never an error


def test_batch_size_changes_nothing_but_the_chunking(tmp_path: Path) -> None:
    small, large = tmp_path / "small.rrd", tmp_path / "large.rrd"
    run = _log_run(small, batch_rows=7)
    _log_run(large, batch_rows=100_000)
    entity = "/v1/cross/position/estimate"
    a, b = _values(entity_rows(small), entity), _values(entity_rows(large), entity)
    assert a.shape == (len(_drawn(run["estimates"])), 3)
    np.testing.assert_array_equal(a, b)
    assert RrdReader(small).store().summary().count(f"{entity} rows=") > 10


def test_a_time_beyond_nanosecond_range_is_skipped_not_fatal(tmp_path: Path) -> None:
    path = tmp_path / "odd.rrd"
    logger = RerunLogger("odd", time_origin=0.0).save(path)
    for t in (-5.0, 1e30, 7.0, math.nan):
        logger.log_estimate(Estimate("v1", t, 0, (1.0,), (0.0,), (4.0,), (1.0,), ("p",), "normal"))
        logger.log_event(Event("v1", t, "alarm", "p", "odd time"))
    logger.close()
    assert logger.skipped == 4
    times = [r.time_ns for r in entity_rows(path)["/v1/axis0/position/estimate"]]
    assert times == [-5_000_000_000, 7_000_000_000]


def test_band_of_zero_and_negative_variance() -> None:
    np.testing.assert_array_equal(band(3.0, 4.0), [-1.0, 3.0, 7.0])
    np.testing.assert_array_equal(band(3.0, 0.0), [3.0, 3.0, 3.0])
    np.testing.assert_array_equal(band(3.0, -1e-18), [3.0, 3.0, 3.0])  # round-off below zero: no NaN
    np.testing.assert_array_equal(band([1.0, 2.0], [1.0, 9.0]), [[-1.0, 1.0, 3.0], [-4.0, 2.0, 8.0]])


def _views(path: Path, which: int = 0) -> dict[str, dict[str, list]]:
    """Per view of a blueprint of a file: its class, name, origin, contents and visible time ranges."""
    reader = RrdReader(path)
    views: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for chunk in reader.store(store=reader.blueprints()[which]).stream():
        parts = chunk.entity_path.split("/")
        if len(parts) < 3 or parts[1] != "view":
            continue
        for name, cells in chunk.to_record_batch().to_pydict().items():
            views[parts[2]][name.split(":")[-1]] += [c[0] if isinstance(c, list) and len(c) == 1 and
                                                     isinstance(c[0], str) else c for c in cells if c is not None]
    return views


def test_blueprint_lays_out_every_vehicle_axis_and_parameter_kind(tmp_path: Path) -> None:
    assert isinstance(build_blueprint(["v1", "v2"], {"v1": ["along", "cross"], "v2": ["x"]}), rrb.Blueprint)
    path = save_blueprint(tmp_path / "adaptnav.rbl", ["v1", "v2"], {"v1": ["along", "cross"], "v2": ["x"]},
                          {"v1": ["C2", "sigma2"], "v2": ["B2"]})
    views = _views(path)
    origins = {v["space_origin"][0] for v in views.values()}
    assert {"/v1/along/position", "/v1/cross/velocity", "/v2/x/position", "/v1/along/innovation",
            "/v1/variance", "/v1/params/C2", "/v1/params/sigma2", "/v2/params/B2", "/v1/events",
            "/fleet/sigma", "/fleet/mode"} <= origins
    assert "/v2/params/C2" not in origins
    series = [v for v in views.values() if v["class_identifier"] == ["TimeSeries"]]
    assert len(series) == 2 * 2 + 2 + 1 + 2 + (2 + 1 + 1 + 1) + 1  # signals, innovations, variance, params, fleet
    unbounded = {"start": None, "end": None}  # how Rerun stores an infinite boundary at both ends
    for view in series:  # every plot shows the whole run, on the time axis and in the data it takes
        assert view["ranges"] == [[{"timeline": "time", "range": unbounded}]]
        assert view["view_range"] == [[unbounded]]
    states = [v for v in views.values() if v["class_identifier"] == ["StateTimeline"]]
    assert len(states) == 3  # each vehicle's mode and sensors, and the fleet's modes
    with pytest.raises(ValueError, match="vehicle"):
        build_blueprint([], ["x"])
    with pytest.raises(ValueError, match="axis"):
        build_blueprint(["v1"], [])


def test_a_new_parameter_kind_extends_the_dashboard(tmp_path: Path) -> None:
    path = tmp_path / "p.rrd"
    logger = RerunLogger("p", axes={"v1": ["x"]}).save(path)
    logger.log_estimate(Estimate("v1", 0.0, 0, (1.0,), (0.0,), (4.0,), (1.0,), ("p",), "normal"))
    logger.log_params(ParamReport("v1", 0.0, {"A2": ParamValue(0.5, 0.1)}, {"p": {"sigma2": ParamValue(2.0, 0.0)}}))
    logger.close()
    rows = entity_rows(path)
    np.testing.assert_allclose(rows["/v1/params/A2/motion"][0].value, np.log10([0.5, 0.7]))
    np.testing.assert_allclose(rows["/v1/params/A2/motion/minus_2se"][0].value, np.log10([0.3]))

    # a blueprint is sent again with a plot for the new kind (a store of its own; the newest is active)
    count = len(RrdReader(path).blueprints())
    origins = [{v["space_origin"][0] for v in _views(path, i).values()} for i in range(count)]
    assert any("/v1/params/A2" in o for o in origins) and not all("/v1/params/A2" in o for o in origins)


def test_errors_against_the_truth_with_their_band_around_zero(logged, rows) -> None:
    _, run = logged
    drawn = _drawn(run["estimates"])
    t_truth = np.array([tr.t for tr in run["truth"]]) - T0
    for k, axis in enumerate(("along", "cross")):
        errors = _values(rows, f"/v1/{axis}/error/position")
        times = np.array([r.time_ns for r in rows[f"/v1/{axis}/error/position"]]) / 1e9
        # every drawn estimate but the last (after the last truth record: it waits for one, in vain)
        assert len(drawn) - 1 <= len(errors) <= len(drawn)
        paired = drawn[:len(errors)]
        truth = np.interp(times, t_truth, [tr.position[k] for tr in run["truth"]])
        np.testing.assert_allclose(errors[:, 1], [e.position[k] for e in paired] - truth, rtol=0, atol=1e-6)
        two_sigma = 2.0 * np.sqrt([e.var_position[k] for e in paired])
        np.testing.assert_allclose(errors[:, 2], errors[:, 1] + two_sigma, rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(errors[:, 0], errors[:, 1] - two_sigma, rtol=1e-9, atol=1e-6)


def _series_names(path: Path) -> dict[str, list[str]]:
    return {entity: rows[0].value for entity, rows in entity_rows(path, "SeriesLines:names").items()} | {
        entity: rows[0].value for entity, rows in entity_rows(path, "SeriesPoints:names").items()}


def test_every_series_is_named_and_a_series_that_is_never_drawn_is_not_logged(tmp_path: Path) -> None:
    path = tmp_path / "names.rrd"
    logger = RerunLogger("n", axes={"v1": ["x"]}).save(path)
    logger.log_sample("v1", "gps", SensorSample(0.0, "position", (1.0,)))
    logger.log_estimate(Estimate("v1", 0.0, 0, (1.0,), (0.0,), (4.0,), (1.0,), ("gps",), "normal"))
    logger.log_params(ParamReport("v1", 0.0, {"C2": ParamValue(100.0, 80.0)},
                                  {"gps": {"sigma2": ParamValue(2.0, 0.1), "B2": ParamValue(0.0, 0.0)}}))
    logger.close()
    names = _series_names(path)
    assert "/v1/params/B2/gps" not in names  # log10 of 0: no line, so no legend entry either
    assert names["/v1/params/sigma2/gps"] == ["gps [m²·s]", "gps +2 SE"]  # the unit of a position meter's
    assert "/v1/params/C2/motion/minus_2se" not in names  # 100 - 2 x 80 < 0: nothing to draw below
    assert names["/v1/x/position/gps"] == ["gps"] and names["/v1/x/position/estimate"] == ["−2σ", "estimate", "+2σ"]
    rows = entity_rows(path)
    assert all(entity in names for entity in rows)  # every series logged has its names


def test_the_sensors_leaving_at_the_end_of_a_simulated_run_are_said_to_be_that(tmp_path: Path) -> None:
    path = tmp_path / "end.rrd"
    logger = RerunLogger("e", axes={"v1": ["x"]}, run_ends={"v1": 10.0}).save(path)
    logger.log_estimate(Estimate("v1", 0.0, 0, (1.0,), (0.0,), (4.0,), (1.0,), ("gps",), "normal"))
    logger.log_event(Event("v1", 5.0, "sensor_left", "gps", "liveliness; filter uses nothing", Code.LIVELINESS))
    logger.log_event(Event("v1", 10.0, "sensor_left", "gps", "liveliness; filter uses nothing", Code.LIVELINESS))
    logger.close()
    texts = [r.value[0] for r in entity_rows(path, "TextLog:text")["/v1/events"]]
    levels = [r.value[0] for r in entity_rows(path, "TextLog:level")["/v1/events"]]
    assert "filter uses nothing" in texts[0] and levels[0] == "WARN"  # during the run: a loss
    assert "the simulation ended" in texts[1] and "uses nothing" not in texts[1] and levels[1] == "INFO"


def test_titles_carry_units_and_a_truth_adds_the_error_plots(tmp_path: Path) -> None:
    from adaptnav.io.rerun.blueprint import axis_end, readable_range

    path = save_blueprint(tmp_path / "t.rbl", ["v1"], {"v1": ["x"]}, errors={"v1"})
    names = {v["display_name"][0] for v in _views(path).values() if v.get("display_name")}
    assert {"x: position [m]", "x: velocity [m/s]", "x: position error [m]", "x: velocity error [m/s]",
            "x: innovations [predicted σ]", "predicted error variance [log10 m², log10 m²/s²]",
            "C2 [log10 m²/s²]", "beta [log10 1/s]", "sigma2 [log10, unit in legend]",
            "predicted position σ of each vehicle [log10 m]"} <= names
    for lo, hi in ((0.0, 2340.0), (-5.0, 5.0), (1e5, 1e5 + 3.0)):  # 2 to 5 powers of ten: labelled
        a, b = readable_range(lo, hi)
        ratio = (b - a) / 10.0 ** math.floor(math.log10(b - a))
        assert a < lo and b > hi and 2.0 <= ratio <= 5.0 + 1e-9
    assert axis_end(599.8) > 600.0 and axis_end(100.0) == pytest.approx(103.0)
