"""Optimal steady-state design (ch. 3-11): Riccati steady state, transfer functions, the book's
closed forms, which sensors an optimal structure uses, and criticality to mistuned parameters."""

from adaptnav.synthesis.criticality import Mistuning, criticality, criticality_table, mistuned_variances
from adaptnav.synthesis.regions import Alternative, StructureAnalysis, analyze, book_closed_form
from adaptnav.synthesis.riccati import (
    DiscreteSteadyState,
    SteadyState,
    design,
    discrete_steady_state,
    steady_state,
)
from adaptnav.synthesis.transfer import TransferFunction, TransferSummary, summarize, transfer_functions

__all__ = [
    "Alternative",
    "DiscreteSteadyState",
    "Mistuning",
    "SteadyState",
    "StructureAnalysis",
    "TransferFunction",
    "TransferSummary",
    "analyze",
    "book_closed_form",
    "criticality",
    "criticality_table",
    "design",
    "discrete_steady_state",
    "mistuned_variances",
    "steady_state",
    "summarize",
    "transfer_functions",
]
