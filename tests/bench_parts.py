"""What the tests take from the benchmarks (:mod:`adaptnav.apps.bench`), in one place: the harness and
its configurations, the peers and the reference filter, the structure and service benchmarks, and
the helpers of the tuning benchmark that tests share."""

from adaptnav.apps.bench import family_streams, harness
from adaptnav.apps.bench.efficiency import efficiency_rows
from adaptnav.apps.bench.family import seeds as family_seeds
from adaptnav.apps.bench.harness import bench_scenario
from adaptnav.apps.bench.harness_configs import nominal, scaled_white, white_only
from adaptnav.apps.bench.peers import (
    PEERS,
    CovarianceMatchingKF,
    EMOffline,
    MahalanobisGateKF,
    NominalKF,
    SageHusaKF,
    VBAdaptiveKF,
)
from adaptnav.apps.bench.peers.ideal import ScheduledReference, known_schedules
from adaptnav.apps.bench.reference import ReferenceFilter
from adaptnav.apps.bench.service import run_load
from adaptnav.apps.bench.structure import FDI, GATE, MAHALANOBIS, run_case
from adaptnav.apps.bench.structure_cases import CASES, Case
from adaptnav.apps.bench.structure_metrics import worst_excursion
from adaptnav.apps.bench.tuning_axes import JOINED, join

__all__ = [
    "CASES", "FDI", "GATE", "JOINED", "MAHALANOBIS", "PEERS", "Case", "CovarianceMatchingKF", "EMOffline",
    "MahalanobisGateKF", "NominalKF", "ReferenceFilter", "SageHusaKF", "ScheduledReference", "VBAdaptiveKF",
    "bench_scenario", "efficiency_rows", "family_seeds", "family_streams",
    "harness", "join", "known_schedules", "nominal", "run_case", "run_load",
    "scaled_white", "white_only", "worst_excursion",
]
