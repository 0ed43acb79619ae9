"""The dashboards rendered headless by Rerun's native viewer (Vulkan, Mesa's software driver in CI):
every view loads without an error report and the plots are drawn, in their colours, across the
whole run; read back from the file, every view of the blueprint has data and every series a name."""

from __future__ import annotations

import io
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from rerun.chunk import RrdReader

from adaptnav.engine import Engine
from adaptnav.io.rerun import styles
from adaptnav.io.rerun.log import RerunLogger
from adaptnav.io.rerun.readback import entity_rows
from adaptnav.io.rerun.screenshot import HeadlessViewer, viewer_binary, vulkan_available
from adaptnav.sim import load_scenario, simulate

needs_viewer = pytest.mark.skipif(
    not vulkan_available() or viewer_binary() is None,
    reason="needs a Vulkan driver (apt-get install mesa-vulkan-drivers) and the Rerun viewer",
)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Ten minutes of the aircraft (radio position meter and Doppler velocity meter) through the engine."""
    path = tmp_path_factory.mktemp("shot") / "run.rrd"
    sim = simulate(load_scenario("aircraft_pos_vel"), seed=2)
    engine = Engine(sim.engine_config().model_copy(update={"innovations": True}))
    ends = {v: 600.0 for v in sim.axes}  # the run is cut at 600 s (the time axes end past +10m)
    logger = RerunLogger("shot", axes=sim.axes, run_ends=ends).save(path)
    for m in sim.messages():
        if m.t > 600.0:
            break
        if m.topic_kind == "sensor":
            logger.log_sample(m.vehicle, m.sensor, m.payload)
            logger.log_outputs(engine.feed(m.vehicle, m.sensor, m.payload))
        elif m.topic_kind == "truth":
            logger.log_truth(m.vehicle, m.payload)
    logger.close()
    return path


POSITION = "along: position [m]"
ERROR = "along: position error [m]"
INNOVATIONS = "along: innovations [predicted σ]"
VARIANCE = "predicted error variance [log10 m², log10 m²/s²]"
SIGMA2 = "sigma2 [log10, unit in legend]"


def _near(image: np.ndarray, rgb: list[int]) -> np.ndarray:
    """Pixels of a colour's hue, at least 40 % as bright (thin lines and crosses are drawn blended
    with the dark background): RGB direction within about 10 degrees."""
    pixels = image[..., :3].astype(float)
    target = np.array(rgb, dtype=float)
    norm = np.linalg.norm(pixels, axis=-1)
    cosine = (pixels @ target) / np.maximum(norm * np.linalg.norm(target), 1e-9)
    return (cosine > 0.985) & (norm > 0.4 * np.linalg.norm(target))


def _rgba_hex(value: int) -> list[int]:
    return [(value >> 24) & 255, (value >> 16) & 255, (value >> 8) & 255]


@needs_viewer
def test_every_view_loads_and_draws_its_data(recording: Path, tmp_path: Path) -> None:
    with HeadlessViewer(size=(1600, 1000)) as viewer:
        state = viewer.open(recording)
        views = {v.name: v for v in state.views}
        assert not [(v.name, r.summary) for v in state.views for r in v.reports if r.severity == "error"]
        whole = np.asarray(Image.open(io.BytesIO(viewer.screenshot())))
        shots = {name: np.asarray(Image.open(io.BytesIO(viewer.screenshot(views[name].view_id, settle_s=0.2))))
                 for name in (POSITION, INNOVATIONS, VARIANCE, "mode and sensors in use", SIGMA2, ERROR)}
    for i, shot in enumerate(shots.values()):  # kept with the test run, for a person to look at
        Image.fromarray(shot).save(tmp_path / f"view{i}.png")
    Image.fromarray(whole).save(tmp_path / "dashboard.png")
    assert whole.shape[0] >= 1000 and whole.shape[1] >= 1600
    assert {POSITION, "cross: velocity [m/s]", "events", "B2 [log10, unit in legend]", ERROR,
            "predicted position σ of each vehicle [log10 m]"} <= set(views)

    position = shots[POSITION]
    estimate = _near(position, styles.ESTIMATE) | _near(position, styles.BAND)
    # the estimate and its band are lines across the whole run: drawn in most pixel columns of the plot
    assert estimate.any(axis=0).mean() > 0.5, estimate.any(axis=0).mean()
    sensors = [_near(position, c).sum() for c in styles.SENSORS[:2]]
    assert max(sensors) > 200  # the radio's measurements, as crosses
    assert _near(position, styles.TRUTH).sum() > 50

    innovations = shots[INNOVATIONS]
    assert min(_near(innovations, c).sum() for c in styles.SENSORS[:2]) > 200  # both sensors' points

    variance = shots[VARIANCE]
    for quantity in ("position", "velocity"):  # each axis in a colour of its own (here both axes have one
        drawn = [_near(variance, styles.VARIANCE[quantity][k]).any(axis=0).mean() for k in range(2)]
        assert max(drawn) > 0.5, (quantity, drawn)  # variance: the cross line covers the along line)

    error = shots[ERROR]  # the error against the truth, and its band, drawn apart in two colours
    assert _near(error, styles.ESTIMATE).any(axis=0).mean() > 0.5
    assert _near(error, styles.BAND).any(axis=0).mean() > 0.5

    lanes = shots["mode and sensors in use"]
    normal = _near(lanes, _rgba_hex(styles.MODE_COLOURS["normal"]))
    assert normal.sum() > 2000 and normal.any(axis=0).mean() > 0.5  # 'normal' and 'in use' lanes, whole run

    sigma2 = shots[SIGMA2]
    for c in styles.SENSORS[:2]:  # each sensor's value (and its light ±2 SE lines) across the run
        assert (_near(sigma2, c) | _near(sigma2, styles.light(c))).any(axis=0).mean() > 0.5


def _blueprint_views(path: Path) -> list[tuple[str, str, list[str]]]:
    """(class, origin, contents) of every view of the fullest blueprint in ``path`` (the logger sends one
    whenever the layout grows)."""
    reader = RrdReader(path)
    return max((_views_of(reader, b) for b in reader.blueprints()), key=len)


def _views_of(reader: RrdReader, blueprint: object) -> list[tuple[str, str, list[str]]]:
    views: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for chunk in reader.store(store=blueprint).stream():
        parts = chunk.entity_path.split("/")
        if len(parts) >= 3 and parts[1] == "view":
            for name, cells in chunk.to_record_batch().to_pydict().items():
                views[parts[2]][name.split(":")[-1]] += [c for c in cells if c is not None]
    out = []
    for v in views.values():
        origin = v["space_origin"][0]
        origin = origin[0] if isinstance(origin, list) else origin
        contents = [q for qs in v.get("query", []) for q in (qs if isinstance(qs, list) else [qs])]
        out.append((v["class_identifier"][0][0] if isinstance(v["class_identifier"][0], list)
                    else v["class_identifier"][0], origin, contents))
    return out


def test_every_view_has_data_and_every_series_a_name(recording: Path) -> None:
    """Read back: each view of the dashboards shows at least one entity with rows, and every scalar series
    logged carries a name for the legend (as many names as series)."""
    data: dict[str, int] = {}
    for component in ("Scalars:scalars", "StateChange:state", "TextLog:text"):
        for entity, rows in entity_rows(recording, component).items():
            data[entity] = data.get(entity, 0) + sum(1 for r in rows if r.time_ns is not None)
    views = _blueprint_views(recording)
    assert len(views) > 15
    for kind, origin, contents in views:
        included = [c.removeprefix("+ ").strip() for c in contents if not c.startswith("-")] or [f"{origin}/**"]
        def covered(entity: str, included: list[str] = included, origin: str = origin) -> bool:
            for pattern in included:
                pattern = pattern.replace("$origin", origin)
                base = pattern.removesuffix("/**")
                if entity == base or (pattern.endswith("/**") and entity.startswith(base.rstrip("/") + "/")):
                    return True
            return False
        assert any(covered(e) and n > 0 for e, n in data.items()), (kind, origin, contents)
    scalars = entity_rows(recording)
    names = {e: r[0].value for e, r in entity_rows(recording, "SeriesLines:names").items()} | {
        e: r[0].value for e, r in entity_rows(recording, "SeriesPoints:names").items()}
    for entity, rows in scalars.items():
        assert entity in names, entity
        assert len(names[entity]) == len(rows[0].value) and all(names[entity]), (entity, names[entity])
    assert "truth" in names["/aircraft/along/position/truth"] and names["/aircraft/along/position/radio"] == ["radio"]
