"""Monte Carlo: with the true parameters the published variance is honest.

Over independent simulated runs, err^2 / predicted variance at a fixed time is chi-square with one
degree of freedom per run and axis when the filter is calibrated, so the mean over n runs-and-axes lies
in [chi2.ppf(a/2, n), chi2.ppf(1 - a/2, n)] / n with probability 1 - a. The test uses a = 1e-3 at
three well separated times per run (a Bonferroni bound over all checks keeps the false-alarm rate
below 1 %).

What it can see: with 40 runs the band is [0.56, 1.60] for two axes (n = 80) and [0.42, 1.90] for one
(n = 40), so it fails a published variance off by a factor of two (of 2.4 with one axis), not one
20 % off (that takes n of about 600 per time, [0.82, 1.20]; averaging over each run's time does not
buy it, since the position errors follow the meters' slow biases: in the two-axis scenarios the
per-run mean NEES spreads by 0.7-0.95 over runs). The 20 % is shown by the harness's calibration
test (tests/test_bench_harness.py) and the oracle tests of the honest variance
(tests/test_accuracy_held_values.py, tests/test_accuracy_parameter_uncertainty.py).
"""

import functools

import numpy as np
import pytest
from scipy.stats import chi2

from adaptnav.engine import Engine
from adaptnav.evaluation.metrics import TWO_SIGMA_COVERAGE, calibration
from adaptnav.evaluation.tracks import run_against_truth
from adaptnav.sim import load_scenario, simulate

RUNS = 40
ALPHA = 1e-3
SHARED = "aircraft_pos_vel"
"""The scenario whose runs both tests read (the 2-sigma test its first 20): run once, under pytest-xdist
on one worker (the group below)."""
_GROUP = pytest.mark.xdist_group("accuracy-calibration-shared-runs")


def _band(n: int) -> tuple[float, float]:
    return chi2.ppf(ALPHA / 2, n) / n, chi2.ppf(1 - ALPHA / 2, n) / n


def _run(name: str, seed: int) -> dict:
    """The tracks against the truth of the ideal engine (the true parameters) on one simulated run."""
    sim = simulate(load_scenario(name), seed=seed)
    return run_against_truth(sim.messages(), Engine(sim.engine_config()))


@functools.cache
def _shared_runs() -> tuple[dict, ...]:
    return tuple(_run(SHARED, seed) for seed in range(1, RUNS + 1))


def _runs(name: str):
    """Runs 1..RUNS of ``name``: those of :data:`SHARED` kept for the 2-sigma test, the others made as
    they are read."""
    return _shared_runs() if name == SHARED else (_run(name, seed) for seed in range(1, RUNS + 1))


@pytest.mark.parametrize("name", ["aircraft_position", pytest.param(SHARED, marks=_GROUP), "aircraft_pos_vel_ins",
                                  "ship"])
def test_predicted_variance_matches_the_monte_carlo_error_variance(name):
    scenario = load_scenario(name)
    times = scenario.duration * np.array([0.3, 0.6, 0.95])
    ratios = {k: [] for k in range(len(times))}
    ratios_v = {k: [] for k in range(len(times))}
    for tracks in _runs(name):
        for tr in tracks.values():
            for k, t in enumerate(times):
                i = int(np.searchsorted(tr.t, t))
                assert tr.modes[i] != "initializing"
                ratios[k].extend(tr.position_error[i] ** 2 / tr.var_position[i])
                ratios_v[k].extend(tr.velocity_error[i] ** 2 / tr.var_velocity[i])
    for k in ratios:
        for what, r in (("position", ratios[k]), ("velocity", ratios_v[k])):
            lo, hi = _band(len(r))
            nees = np.mean(r)
            assert lo < nees < hi, f"{name} {what} at t={times[k]:.0f}: NEES {nees:.3f} not in [{lo:.3f}, {hi:.3f}]"


@_GROUP
def test_two_sigma_band_holds_about_95_percent_of_the_errors():
    scenario = load_scenario(SHARED)
    errs, vars_ = [], []
    for tracks in _shared_runs()[:20]:  # seeds 1-20
        for tr in tracks.values():
            part = tr.after(scenario.duration / 4)
            errs.append(part.position_error[::50])
            vars_.append(part.var_position[::50])
    c = calibration(np.concatenate(errs), np.concatenate(vars_))
    # samples 50 apart within a run are correlated; the band allows for an effective n of a tenth
    n_eff = c.n / 10
    p = TWO_SIGMA_COVERAGE
    se = np.sqrt(p * (1 - p) / n_eff)
    # 2160 samples, n_eff 216: the band is +-0.057; a variance 20 % too large or too small moves the
    # coverage by +0.017 or -0.028, inside it (this checks the shape of the band, not a 20 % error)
    assert abs(c.inside_2sigma - p) < 4 * se
