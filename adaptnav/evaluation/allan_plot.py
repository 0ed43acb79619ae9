"""The Allan deviation curves of ``adaptnav evaluate --allan-png FILE.png`` as a log-log PNG (matplotlib).

One panel per sensor axis: the noise model's ADEV (a line, with its +-1 SE band where the parameters were
estimated), the raw samples' and the residuals' overlapping ADEV with their confidence intervals as error
bars. matplotlib is the optional extra ``plot``; it is imported only here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from adaptnav.evaluation.allan import AllanEntry

COLORS = {"model": "0.2", "raw": "#e67800", "residual": "#006edc"}


def save_png(entries: Sequence[AllanEntry], path: str, dpi: int = 110) -> None:
    """Write the panels of ``entries`` (those with a curve) to ``path``; OSError if it cannot be written."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    shown = [e for e in entries if e.raw is not None or e.residual is not None]
    cols = 1 if len(shown) <= 1 else 2
    rows = max(math.ceil(len(shown) / cols), 1)
    fig, axes = plt.subplots(rows, cols, figsize=(6.4 * cols, 4.2 * rows), squeeze=False)
    try:
        for ax, e in zip(axes.flat, shown, strict=False):
            _panel(ax, e)
        for ax in list(axes.flat)[len(shown):]:
            ax.set_axis_off()
        if not shown:
            axes.flat[0].text(0.5, 0.5, "no sensor with enough samples", ha="center", va="center")
        fig.tight_layout()
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)


def _panel(ax: object, e: AllanEntry) -> None:
    curves = {name: c for name, c in (("raw", e.raw), ("residual", e.residual)) if c is not None}
    for name, c in curves.items():
        ok = c.adev > 0
        err = np.vstack([c.adev - c.lo, c.hi - c.adev])[:, ok]
        ax.errorbar(c.tau[ok], c.adev[ok], yerr=err, fmt="o-", ms=3, lw=1.2, capsize=2, color=COLORS[name],
                    label=f"{name} ({c.n} samples, {c.ci:.0%} interval)")
    if e.model is not None and curves:
        ms = np.unique(np.concatenate([c.m for c in curves.values()]))
        tau, adev, se = ms * e.dt, e.model.adev(ms, e.dt), e.model.adev_se(ms, e.dt)
        ax.plot(tau, adev, "-", lw=2.0, color=COLORS["model"], label="model")
        if np.any(se > 0):
            ax.fill_between(tau, np.maximum(adev - se, adev * 1e-3), adev + se, color=COLORS["model"], alpha=0.15,
                            lw=0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.grid(True, which="both", lw=0.3, alpha=0.6)
    ax.set_xlabel("tau (s)")
    ax.set_ylabel("Allan deviation")
    ax.set_title(f"{e.vehicle} {e.sensor} ({e.kind}) {e.axis}", fontsize=10)
    ax.legend(fontsize=8)
