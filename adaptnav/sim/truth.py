"""Ground truth: the joint state of the motion and of every sensor's error processes, per axis.

The state is the estimator's own (:func:`adaptnav.models.assemble`: s, c1, u, va, c2, a, <sensor>.b,
<sensor>.n4/.d/.eta, <sensor>.zeta), propagated between consecutive event times t_k with the exact
Van Loan step of the model in effect at t_k (no Euler steps):

    x_{k+1} = Phi x_k + w_k,   w_k ~ N(0, Qd),   (Phi, Qd) = van_loan(F, Qc, t_{k+1} - t_k).

Every axis is an independent realisation of the same model (the book's decoupling, section 2.1).
"""

from __future__ import annotations

import numpy as np

from adaptnav.filters.discretize import van_loan
from adaptnav.models.statespace import StateSpaceModel
from adaptnav.sim.scenario import INITIAL_STATES, TruthInit, per_axis


def initial_state(model: StateSpaceModel, truth: TruthInit, n_axes: int,
                  rng: np.random.Generator) -> np.ndarray:
    """x(0) per axis, shape (n, n_axes): drawn from N(0, P0), then c0, c1, c2 as the scenario sets them
    (a value, or a draw with the given std); a diffuse prior always has one of the two (validated)."""
    x = np.sqrt(np.diag(model.P0))[:, None] * rng.standard_normal((model.n, n_axes))
    for name, state in INITIAL_STATES.items():
        if state not in model.states:
            continue
        i = model.index(state)
        value, std = getattr(truth, name), getattr(truth, f"{name}_std")
        if value is not None:
            x[i] = per_axis(value, n_axes)
        elif std is not None:
            x[i] = std * rng.standard_normal(n_axes)
    return x


def _noise_factor(Qd: np.ndarray) -> np.ndarray:
    """L with L L^T = Qd, for a positive semi-definite Qd (constant states have zero rows)."""
    w, V = np.linalg.eigh(Qd)
    return V * np.sqrt(np.clip(w, 0.0, None))


def propagate(
    grid_ns: np.ndarray,
    models: list[StateSpaceModel],
    x0: np.ndarray,
    redraw: dict[int, np.ndarray],
    reset: dict[int, np.ndarray],
    rng: np.random.Generator,
) -> np.ndarray:
    """The state at every grid time, shape (len(grid), n, n_axes).

    ``models[k]`` drives the step from grid[k] to grid[k + 1] (all share one state layout). At grid
    index i the states ``redraw[i]`` are first drawn afresh from their prior (a sensor's error states
    when it is first switched on), then the state is stored, then the states ``reset[i]`` are set to
    zero (an accelerometer's interval integrator after a sample or at a window start).
    """
    n, n_axes = x0.shape
    states = np.empty((len(grid_ns), n, n_axes))
    steps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    x = x0.copy()
    for i in range(len(grid_ns)):
        if i:
            model = models[i - 1]
            dt = int(grid_ns[i] - grid_ns[i - 1])
            step = steps.get((id(model), dt))
            if step is None:
                Phi, Qd = van_loan(model.F, model.Qc, dt * 1e-9)
                step = steps[id(model), dt] = (Phi, _noise_factor(Qd))
            x = step[0] @ x + step[1] @ rng.standard_normal((n, n_axes))
        fresh = redraw.get(i)
        if fresh is not None:
            prior_std = np.sqrt(np.diag(models[i - 1].P0))[fresh]
            x[fresh] = prior_std[:, None] * rng.standard_normal((fresh.size, n_axes))
        states[i] = x
        zero = reset.get(i)
        if zero is not None:
            x[zero] = 0.0
    return states
