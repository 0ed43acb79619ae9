"""Is a set of values a lattice offset + k q, and what is q: the batch search and the level fit behind
the streaming detector of :mod:`.quantization`.

**Candidates.** The differences of lattice values are multiples of q, whatever the offset; so are the
gaps between the sorted distinct values, and the smallest of them are q itself or a few q (a fine
quantum against the noise leaves levels unvisited). The candidates are the smallest distinct gaps
divided by 1 ... :data:`MAX_DIVISOR`, a non-lattice value (a spike) only adding wrong ones. A candidate
is refined on the chain of gaps (the sum of the gaps that are near-multiples of it over the sum of the
multiples; consecutive gaps telescope, so the sum is the end-to-end difference and its error does not
grow with the number of levels), with the multiples admitted widening stepwise.

**Evidence rule.** With the refined q, every distinct value has a residual (x - origin) / q - k in
[-1/2, 1/2) (the origin by the circular mean of the phases); it is a *hit* when |residual| <= tau
(:attr:`LatticeRule.tolerance`, 0.04). A continuous distribution spread over many q has uniform phases:
each value is a hit with probability p0 = 2 tau independently, so the hits among D distinct values are
Binomial(D, p0); three of them are fitted by construction (the two ends of the gap that proposed q, and
the origin). A candidate passes when

* at least :attr:`~LatticeRule.min_share` (0.8) of the D distinct values are hits (robust to a fifth
  of non-lattice values), and
* P(Binomial(D - 3, p0) >= hits - 3) <= :attr:`~LatticeRule.alpha` / (number of candidates tried)
  (Bonferroni over the candidates of one search; alpha = 1e-10),

and the step is the largest passing candidate (every q / m passes too; the data cannot tell a lattice
from one of its sublattices they never leave). Distinct values, not samples, are counted: a stuck
sensor repeating one value is one value. A step below 1e-9 of the values' magnitude is never proposed
(float32 rounding would put every value of a binade on it).

**Level fit.** x = origin + q k by least squares over distinct levels, its residual variance s^2 on
N - 2 degrees of freedom and SE(q) = s / sqrt(sum (k - mean k)^2): the residuals are the printing
rounding of the values, independent from level to level.

**Few levels.** A coarse step against the noise leaves fewer levels than the evidence rule needs
(about ten), but then every level is seen again and again, which a continuous channel never does, and
the levels are contiguous. :func:`find_levels` takes :attr:`LatticeRule.min_levels` (5) or more levels
each seen at least twice, holding at least ``min_share`` of the samples, whose gaps all equal their
mean within ``fine_tolerance``: by chance, each gap but the first with probability at most
2 fine_tolerance, (4e-3)^3 = 6e-8 for five levels. Bounded memory: :class:`LevelFit` keeps the
:data:`EXTREME_LEVELS` lowest and highest levels seen, which carry most of the information on q
(sum (k - mean k)^2 is largest there).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
from scipy.stats import binom

MAX_DIVISOR = 12
"""A candidate step is a small gap divided by 1 ... MAX_DIVISOR."""
BASE_GAPS = 8
"""How many of the smallest distinct gaps propose candidates."""
RELATIVE_RESOLUTION = 1e-6
"""The least step proposed, relative to the values' magnitude. float32 resolves 1.2e-7 of it: values that
passed through float32 lie on a lattice within each binade, which is not a quantisation of the sensor,
and a step this fine sets a floor of 1e-13 of the values' square, which no filter notices."""
FITTED = 3
"""Hits fitted by construction in a search (two ends of a gap, the origin): left out of the evidence."""
FLOAT_EPS = float(np.finfo(float).eps)
MAX_DECIMALS = 12
"""The most decimals :func:`decimal_resolution` looks for."""
EXTREME_LEVELS = 32
"""Levels kept at each end by :class:`LevelFit`."""


@dataclass(frozen=True)
class LatticeRule:
    """The evidence rule's constants (module docstring)."""

    tolerance: float = 0.04
    """A value is on the lattice when its residual is within this share of q (p0 = 2 tolerance)."""
    fine_tolerance: float = 0.002
    """The evidence is also counted at this tolerance (values printed precisely enough: fewer levels
    make the case)."""
    min_share: float = 0.8
    """The least share of distinct values on the lattice."""
    alpha: float = 1e-10
    """The chance, per search, that a continuous channel passes (split over the candidates)."""
    min_distinct: int = 10
    """The least number of distinct values a search looks at."""
    min_levels: int = 5
    """The least number of repeated, contiguous levels :func:`find_levels` takes for a lattice."""

    def to_dict(self) -> dict:
        return asdict(self)


class Lattice(NamedTuple):
    """A lattice fitted to distinct values: origin + k q."""

    q: float
    origin: float
    hits: int
    distinct: int
    log10_tail: float
    """log10 of the Binomial tail of the hits under uniform phases (the evidence, lower is stronger)."""


def residuals(values: np.ndarray, q: float, origin: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, residual) of values against the lattice origin + k q; residual in [-1/2, 1/2) of q."""
    u = (np.asarray(values, dtype=float) - origin) / q
    k = np.floor(u + 0.5)
    return k, u - k


def log10_tail(hits: int, n: int, p0: float) -> float:
    """log10 P(Binomial(n, p0) >= hits)."""
    if hits <= 0:
        return 0.0
    if hits > n:
        return -math.inf
    return float(binom.logsf(hits - 1, n, p0)) / math.log(10.0)


def base_gaps(gaps: np.ndarray, tolerance: float, count: int = BASE_GAPS) -> list[float]:
    """The ``count`` smallest gaps, each more than ``tolerance`` (relative) away from a smaller one kept."""
    kept: list[float] = []
    for g in np.sort(gaps):
        if not kept or g > kept[-1] * (1.0 + tolerance):
            kept.append(float(g))
            if len(kept) == count:
                break
    return kept


def candidates(gaps: np.ndarray, tolerance: float) -> list[float]:
    """Candidate steps, largest first: the smallest distinct gaps over 1 ... :data:`MAX_DIVISOR`, near
    duplicates (within ``tolerance / 4``, relative) dropped."""
    raw = sorted((g / m for g in base_gaps(gaps, tolerance) for m in range(1, MAX_DIVISOR + 1)), reverse=True)
    out: list[float] = []
    for c in raw:
        if not out or c < out[-1] * (1.0 - tolerance / 4.0):
            out.append(c)
    return out


def refine_on_gaps(gaps: np.ndarray, q: float, tolerance: float) -> float | None:
    """q refined on the gaps that are near-multiples of it, admitting multiples up to 4, 16, 256, all;
    None when too few gaps are near-multiples of small order (the candidate fails at once)."""
    for limit in (4, 16, 256, math.inf):
        r = gaps / q
        m = np.floor(r + 0.5)
        near = (m >= 1) & (m <= limit) & (np.abs(r - m) <= tolerance)
        if limit == 4 and (near.sum() < 4 or near.sum() < 0.5 * (r <= limit + 0.5).sum()):
            return None
        if near.any():
            q = float(gaps[near].sum() / m[near].sum())
    return q


def decimal_resolution(x: np.ndarray) -> float:
    """The unit of the last decimal the values are written with (1e-d, the least d <= :data:`MAX_DECIMALS`
    at which every value is a whole number of it), or 0 where they are not decimals."""
    x = np.asarray(x, dtype=float)
    big = float(np.abs(x).max()) if len(x) else 0.0
    for d in range(MAX_DECIMALS + 1):
        u = x * 10.0**d
        if big * 10.0**d > 1e13:
            break
        if float(np.abs(u - np.round(u)).max()) <= 1e-3:
            return 10.0**-d
    return 0.0


def fit_levels(k: np.ndarray, x: np.ndarray, min_sd: float = 0.0) -> tuple[float, float, float, float]:
    """Least squares x = origin + q k over distinct levels: (q, origin, SE of q, residual SD), the
    residual SD taken as at least ``min_sd`` (the rounding of values written with a few decimals, r / sqrt 12
    for the unit r of their last decimal: levels that all round the same way show no residual, yet
    their rounding moved q)."""
    k = np.asarray(k, dtype=float)
    x = np.asarray(x, dtype=float)
    n = len(k)
    kc = k - k.mean()
    sxx = float(kc @ kc)
    if n < 2 or sxx <= 0.0:
        return math.nan, math.nan, math.inf, math.nan
    x0 = x[0]
    xc = x - x0
    q = float(kc @ (xc - xc.mean())) / sxx
    origin = float(x0 + xc.mean() - q * k.mean())
    if n < 3:
        return q, origin, math.inf, math.nan
    e = x - origin - q * k
    s = max(math.sqrt(float(e @ e) / (n - 2)), min_sd)
    return q, origin, s / math.sqrt(sxx), s


def evaluate_candidate(values: np.ndarray, gaps: np.ndarray, q0: float, rule: LatticeRule) -> Lattice | None:
    """The lattice of step near ``q0`` that the sorted distinct ``values`` lie on, with its hit count
    and evidence, or None when the step does not survive the refinement on the gaps."""
    q = refine_on_gaps(gaps, q0, rule.tolerance)
    if q is None:
        return None
    ref = float(values[len(values) // 2])
    phase = 2.0 * math.pi * (values - ref) / q
    origin = ref + q * math.atan2(float(np.sin(phase).sum()), float(np.cos(phase).sum())) / (2.0 * math.pi)
    for _ in range(2):  # least squares on the hits, then the hits again with the fitted lattice
        k, r = residuals(values, q, origin)
        hit = np.abs(r) <= rule.tolerance
        if hit.sum() < 3:
            return None
        q_fit, origin_fit, _, _ = fit_levels(k[hit], values[hit])
        if not (math.isfinite(q_fit) and q_fit > 0.0):
            return None
        q, origin = q_fit, origin_fit
    k, r = residuals(values, q, origin)
    hits = int((np.abs(r) <= rule.tolerance).sum())
    fine_hits = int((np.abs(r) <= rule.fine_tolerance).sum())
    D = len(values)
    tail = min(log10_tail(hits - FITTED, D - FITTED, 2.0 * rule.tolerance),
               log10_tail(fine_hits - FITTED, D - FITTED, 2.0 * rule.fine_tolerance))
    return Lattice(q, origin, hits, D, tail)


def find_lattice(values: np.ndarray, rule: LatticeRule = LatticeRule(), tests: int = 1) -> Lattice | None:
    """The largest-step lattice that the distinct ``values`` pass the evidence rule on, or None;
    ``tests``: how many searches share the rule's alpha (Bonferroni)."""
    v = np.unique(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if len(v) < rule.min_distinct:
        return None
    scale = max(float(np.abs(v).max()), float(v[-1] - v[0]))
    gaps = np.diff(v)
    gaps = gaps[gaps > scale * RELATIVE_RESOLUTION]
    if len(gaps) < rule.min_distinct - 1:
        return None
    tried = [c for c in candidates(gaps, rule.tolerance) if c > scale * RELATIVE_RESOLUTION]
    threshold = math.log10(rule.alpha / (2 * tests * max(len(tried), 1)))
    for c in tried:
        lat = evaluate_candidate(v, gaps, c, rule)
        if lat is not None and lat.hits >= rule.min_share * lat.distinct and lat.log10_tail <= threshold:
            return lat
    return None


def find_levels(values: np.ndarray, counts: np.ndarray, rule: LatticeRule = LatticeRule()) -> Lattice | None:
    """The lattice of few contiguous levels (module docstring, "Few levels"): the sorted distinct
    ``values`` seen ``counts`` times each, or None."""
    v = np.asarray(values, dtype=float)
    c = np.asarray(counts)
    seen = c >= 2
    levels = v[seen]
    n = len(levels)
    if n < rule.min_levels or c[seen].sum() < rule.min_share * c.sum():
        return None
    q = float(levels[-1] - levels[0]) / (n - 1)
    scale = max(float(np.abs(levels).max()), float(levels[-1] - levels[0]))
    if not q > scale * RELATIVE_RESOLUTION:
        return None
    gaps = np.diff(levels)
    if np.abs(gaps / q - 1.0).max() > rule.fine_tolerance:
        return None
    q, origin, _, _ = fit_levels(np.arange(n, dtype=float), levels)
    evidence = (n - 2) * math.log10(2.0 * rule.fine_tolerance)
    return Lattice(q, origin, n, n, evidence)


class LevelFit:
    """The lowest and highest :data:`EXTREME_LEVELS` distinct levels of a lattice (k, x), and the least
    squares fit over them. Bounded: at most 2 x EXTREME_LEVELS levels whatever the stream."""

    def __init__(self, extremes: int = EXTREME_LEVELS) -> None:
        self.extremes = extremes
        self.k: list[int] = []
        self.x: list[float] = []

    def add(self, k: int, x: float) -> bool:
        """Keep level k (value x) if it is among the extremes; True when the kept set changed."""
        i = bisect.bisect_left(self.k, k)
        if i < len(self.k) and self.k[i] == k:
            return False
        self.k.insert(i, k)
        self.x.insert(i, x)
        if len(self.k) > 2 * self.extremes:
            mid = self.extremes
            del self.k[mid], self.x[mid]
            return i != mid
        return True

    def fit(self) -> tuple[float, float, float, float]:
        """(q, origin, SE of q, residual SD) over the kept levels, the SD at least that of the rounding
        to the values' last decimal (or to float64)."""
        x = np.array(self.x, dtype=float)
        # (values that are no decimals are still float64s, rounded to 2.2e-16 of themselves)
        unit = max(decimal_resolution(x), FLOAT_EPS * float(np.abs(x).max(initial=0.0)))
        return fit_levels(np.array(self.k, dtype=float), x, unit / math.sqrt(12.0))

    def __len__(self) -> int:
        return len(self.k)

    def snapshot(self) -> dict:
        return {"k": list(self.k), "x": list(self.x)}

    def restore(self, snap: dict) -> None:
        self.k = [int(k) for k in snap["k"]]
        self.x = [float(x) for x in snap["x"]]
