"""Exact discretisation of dx = F x dt + dW, E dW dW^T = Qc dt (Van Loan, 1978).

For a step dt: Phi = exp(F dt) and Qd = int_0^dt exp(F s) Qc exp(F^T s) ds, both from one matrix
exponential of the block matrix [[-F, Qc], [0, F^T]] dt. No Euler steps anywhere (docs/design.md, principle 5).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from functools import partial
from typing import Generic, TypeVar

import numpy as np
from scipy.linalg import expm


def van_loan(F: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrix and process-noise covariance of one step of length ``dt`` >= 0.

    Long steps are done by scaling and squaring: the block exponential is taken for dt / 2^k with
    ||F|| dt / 2^k <= 1/2, then Phi(2h) = Phi(h)^2 and Qd(2h) = Phi(h) Qd(h) Phi(h)^T + Qd(h). One
    exponential over a long step would lose digits, because its blocks grow like exp(||F|| dt)
    before they cancel.
    """
    n = F.shape[0]
    norm = float(np.abs(F).sum(axis=1).max()) * dt if n else 0.0
    k = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    h = dt / 2**k
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = Qc
    M[n:, n:] = F.T
    E = expm(M * h)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    for _ in range(k):
        Qd = Phi @ Qd @ Phi.T + Qd
        Phi = Phi @ Phi
    Qd = 0.5 * (Qd + Qd.T)
    return Phi, Qd


StepT = TypeVar("StepT")
FinalT = TypeVar("FinalT")

DIGIT_BITS = 6
"""A step of k nanoseconds is composed of steps of d x 2^(6 j) ns, d the base-64 digits of k."""
LEVELS = 8
"""Digit positions tabulated: steps up to 2^48 ns (3.3 days); longer ones are computed directly."""
TABLES = 32
"""Step tables kept for models met again (a retune that changes only a white level keeps F and Qc)."""


class StepTable(Generic[StepT, FinalT]):
    """Exact steps of any length, each Van Loan exponential computed once.

    A step length (keyed to the nanosecond) met again is a cache hit; a new one is composed from a table
    of steps of d x 64^j ns (d = 1..63, j < :data:`LEVELS`, each computed once by ``exact``, when first
    needed) by the semigroup law of the step: exp(F (a + b)) = exp(F b) exp(F a) and Qd(a + b) = Phi(b)
    Qd(a) Phi(b)^T + Qd(b). At most eight compositions per step instead of one matrix exponential, at
    most 504 exponentials ever (a stream at incommensurate rates, two clocks at 50 and 47.9 Hz, meets a
    new length at nearly every sample): exact up to rounding, as the scaling and squaring inside
    :func:`van_loan` is. Every step is a function of its length alone, whatever came before (a restored
    filter continues bit for bit), so a table serves every filter of the same model.

    ``exact(key)`` gives a step of ``key`` ns in the form the compositions work on, ``compose(first,
    second)`` the step ``first`` then ``second`` in that form, ``finish`` the form the caller is given.
    """

    def __init__(self, exact: Callable[[int], StepT], compose: Callable[[StepT, StepT], StepT],
                 finish: Callable[[StepT], FinalT], size: int = 512) -> None:
        self._exact = exact
        self._compose = compose
        self._finish = finish
        self._size = size
        self._cache: OrderedDict[int, FinalT] = OrderedDict()
        self._digits: dict[int, StepT] = {}

    def get(self, key: int) -> FinalT:
        """The step of ``key`` nanoseconds (>= 0)."""
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        hit = self._finish(self._exact(key) if key >> (DIGIT_BITS * LEVELS) else self._composed(key))
        self._cache[key] = hit
        if len(self._cache) > self._size:
            self._cache.popitem(last=False)
        return hit

    def _composed(self, key: int) -> StepT:
        mask = (1 << DIGIT_BITS) - 1
        digits = self._digits
        out: StepT | None = None
        shift = 0
        while key >> shift:
            part_key = key & (mask << shift)
            if part_key:
                part = digits.get(part_key)
                if part is None:
                    part = digits[part_key] = self._exact(part_key)
                out = part if out is None else self._compose(out, part)
            shift += DIGIT_BITS
        return out if out is not None else self._exact(0)


Step = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(Phi, Phi^T as a contiguous array, Qd) of one step."""


def compose_steps(first: tuple[np.ndarray, np.ndarray], second: tuple[np.ndarray, np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Qd) of the step ``first`` followed by ``second``: (Phi2 Phi1, Phi2 Qd1 Phi2^T + Qd2)."""
    Phi1, Qd1 = first
    Phi2, Qd2 = second
    return Phi2 @ Phi1, Phi2 @ Qd1 @ Phi2.T + Qd2


def _finish(step: tuple[np.ndarray, np.ndarray]) -> Step:
    Phi, Qd = step
    return read_only(Phi.copy(), np.ascontiguousarray(Phi.T), 0.5 * (Qd + Qd.T))


def read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """The arrays, made read-only: a step is shared by every filter of its model."""
    for a in arrays:
        a.setflags(write=False)
    return arrays


def model_key(*arrays: np.ndarray) -> tuple:
    """A key of arrays by their content (shapes and bytes)."""
    return tuple((a.shape, a.tobytes()) for a in arrays)


class SharedTables(Generic[FinalT]):
    """The :data:`TABLES` step tables last used, by the content of what made them."""

    def __init__(self) -> None:
        self._tables: OrderedDict[tuple, FinalT] = OrderedDict()

    def get(self, key: tuple, make: Callable[[], FinalT]) -> FinalT:
        table = self._tables.get(key)
        if table is None:
            table = self._tables[key] = make()
            if len(self._tables) > TABLES:
                self._tables.popitem(last=False)
        else:
            self._tables.move_to_end(key)
        return table


_TABLES: SharedTables[StepTable] = SharedTables()


class DiscretizationCache:
    """Van Loan results per step length for one model, through a :class:`StepTable` shared by every
    cache of the same (F, Qc) (steps are keyed to the nanosecond; the step used is the rounded one, an
    error below 0.5 ns)."""

    def __init__(self, F: np.ndarray, Qc: np.ndarray, size: int = 512) -> None:
        self._table: StepTable[tuple[np.ndarray, np.ndarray], Step] = _TABLES.get(
            model_key(F, Qc), lambda: StepTable(partial(self._exact, F.copy(), Qc.copy()), compose_steps,
                                                _finish, size))

    @staticmethod
    def _exact(F: np.ndarray, Qc: np.ndarray, key: int) -> tuple[np.ndarray, np.ndarray]:
        return van_loan(F, Qc, key * 1e-9)

    def step(self, dt: float) -> Step:
        """(Phi, Phi^T as a contiguous array, Qd) for a step of ``dt`` seconds."""
        return self._table.get(round(dt * 1e9))
