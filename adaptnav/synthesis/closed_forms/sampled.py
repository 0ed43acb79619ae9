"""Exact periodic samples of the coordinate: the sampled predictor of §11.2 (corrected).

Samples s(mT) without error, prediction N steps ahead (N > 1: lost samples). Only the OU part r
matters in steady state; its sampled spectrum is (11.10) with d = e^{-beta T} and the zero mu of
the spectral factor. The book's mu has lost a sign: it is the negative root inside the unit circle.
"""

from __future__ import annotations

import math

from adaptnav.synthesis.closed_forms.result import ClosedForm, require_positive


def sampled_predictor(C2: float, beta: float, T: float, N: int = 1) -> ClosedForm:
    """Predictor K(z) = (A0 z + A1)/(z - mu) (11.13)-(11.14) and its error (11.15):

    kappa = [beta T (1 + d^2) - (1 - d^2)] / [2 beta T d - (1 - d^2)] <= -1, mu = kappa + sqrt(kappa^2 - 1),
    A0 = [1 - mu - d^N (d - mu)]/(1 - d) (corrected sign), A1 = [d^N (d - mu) - d (1 - mu)]/(1 - d),
    D = (C^2/beta^2){2 beta T [N + (mu - d)(1 - d^N)/((1 - d)(1 - mu))]
                     - (1 - d^N)[1 - mu d - d^N (d - mu)]/(1 - mu d)}.
    ``D_small`` is the corrected small-beta T form (C^2/beta^2)(beta T)^3 (2N^3/3 + N^2/sqrt 3) (11.16)."""
    require_positive(C2=C2, beta=beta, T=T)
    if not (isinstance(N, int) and N >= 1):
        raise ValueError(f"N must be an integer >= 1, got {N!r}")
    bT = beta * T
    d = math.exp(-bT)
    one_d2 = -math.expm1(-2.0 * bT)
    kappa = (bT * (1.0 + d * d) - one_d2) / (2.0 * bT * d - one_d2)
    mu = kappa + math.sqrt(kappa * kappa - 1.0)
    dN = d**N
    A0 = (1.0 - mu - dN * (d - mu)) / (1.0 - d)
    A1 = (dN * (d - mu) - d * (1.0 - mu)) / (1.0 - d)
    D = C2 / beta**2 * (
        2.0 * bT * (N + (mu - d) * (1.0 - dN) / ((1.0 - d) * (1.0 - mu)))
        - (1.0 - dN) * (1.0 - mu * d - dN * (d - mu)) / (1.0 - mu * d)
    )
    D2 = C2 / (beta * mu) * (2.0 * T * d - one_d2 / beta)
    return ClosedForm(
        name=f"sampled predictor, {N} step(s) of {T:g} s", equations="(11.10)-(11.16)", D_s=D,
        condition="exact samples, steady state (many samples)",
        corrected="(11.12): mu is the negative root; (11.14): A0 sign of d^N; "
                  "(11.16): (beta T)^3 (2N^3/3 + N^2/sqrt 3)",
        uses=("position",), invariant=False,
        values={"d": d, "kappa": kappa, "mu": mu, "A0": A0, "A1": A1, "D2": D2,
                "D_small": C2 / beta**2 * bT**3 * (2.0 * N**3 / 3.0 + N * N / math.sqrt(3.0))},
    )
