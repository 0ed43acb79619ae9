"""Structure change (book section 12.5): sensor presence, the fault/structure policy that decides
which samples and sensors the filter uses, and the operating mode."""

from adaptnav.structure.fdi import FdiPolicy
from adaptnav.structure.gate import GatePolicy
from adaptnav.structure.policy import Decision, StructurePolicy, Verdict

POLICIES = {"gate": GatePolicy, "fdi": FdiPolicy}
"""Structure policies by the name the configuration gives (``structure = "gate"``): ``gate`` leaves
out outliers; ``fdi`` detects, isolates, quarantines and re-admits faulty sensors (12.5)."""

__all__ = ["POLICIES", "Decision", "FdiPolicy", "GatePolicy", "StructurePolicy", "Verdict"]
