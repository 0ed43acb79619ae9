"""The dashboards rendered headless by Rerun's native viewer (Vulkan, Mesa's software driver in CI):
every view loads without an error report and the plots are drawn, in their colours, across the
whole run."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from adaptnav.engine import Engine
from adaptnav.io.rerun import styles
from adaptnav.io.rerun.log import RerunLogger
from adaptnav.io.rerun.screenshot import HeadlessViewer, viewer_binary, vulkan_available
from adaptnav.sim import load_scenario, simulate

pytestmark = pytest.mark.skipif(
    not vulkan_available() or viewer_binary() is None,
    reason="needs a Vulkan driver (apt-get install mesa-vulkan-drivers) and the Rerun viewer",
)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Ten minutes of the aircraft (radio position meter and Doppler velocity meter) through the engine."""
    path = tmp_path_factory.mktemp("shot") / "run.rrd"
    sim = simulate(load_scenario("aircraft_pos_vel"), seed=2)
    engine = Engine(sim.engine_config().model_copy(update={"innovations": True}))
    logger = RerunLogger("shot", axes=sim.axes).save(path)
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


def test_every_view_loads_and_draws_its_data(recording: Path, tmp_path: Path) -> None:
    with HeadlessViewer(size=(1600, 1000)) as viewer:
        state = viewer.open(recording)
        views = {v.name: v for v in state.views}
        assert not [(v.name, r.summary) for v in state.views for r in v.reports if r.severity == "error"]
        whole = np.asarray(Image.open(io.BytesIO(viewer.screenshot())))
        shots = {name: np.asarray(Image.open(io.BytesIO(viewer.screenshot(views[name].view_id, settle_s=0.2))))
                 for name in ("along: position (estimate ±2σ, measured)", "along: innovations / predicted σ",
                              "predicted error variance, log10", "mode and sensors in use", "sigma2: log10, ±2 SE")}
    for i, shot in enumerate(shots.values()):  # kept with the test run, for a person to look at
        Image.fromarray(shot).save(tmp_path / f"view{i}.png")
    Image.fromarray(whole).save(tmp_path / "dashboard.png")
    assert whole.shape[0] >= 1000 and whole.shape[1] >= 1600
    assert {"along: position (estimate ±2σ, measured)", "cross: velocity (estimate ±2σ, measured)", "events",
            "B2: log10, ±2 SE", "predicted position σ of each vehicle, log10 m"} <= set(views)

    position = shots["along: position (estimate ±2σ, measured)"]
    estimate = _near(position, styles.ESTIMATE) | _near(position, styles.BAND)
    # the estimate and its band are lines across the whole run: drawn in most pixel columns of the plot
    assert estimate.any(axis=0).mean() > 0.5, estimate.any(axis=0).mean()
    sensors = [_near(position, c).sum() for c in styles.SENSORS[:2]]
    assert max(sensors) > 200  # the radio's measurements, as crosses
    assert _near(position, styles.TRUTH).sum() > 50

    innovations = shots["along: innovations / predicted σ"]
    assert min(_near(innovations, c).sum() for c in styles.SENSORS[:2]) > 200  # both sensors' points

    variance = shots["predicted error variance, log10"]
    for quantity in ("position", "velocity"):
        assert _near(variance, styles.VARIANCE[quantity]).any(axis=0).mean() > 0.5, quantity

    lanes = shots["mode and sensors in use"]
    normal = _near(lanes, _rgba_hex(styles.MODE_COLOURS["normal"]))
    assert normal.sum() > 2000 and normal.any(axis=0).mean() > 0.5  # 'normal' and 'in use' lanes, whole run

    sigma2 = shots["sigma2: log10, ±2 SE"]
    for c in styles.SENSORS[:2]:  # each sensor's value (and its light ±2 SE lines) across the run
        assert (_near(sigma2, c) | _near(sigma2, styles.light(c))).any(axis=0).mean() > 0.5
