"""Structure change (book section 12.5): sensor presence, the fault/structure policy that decides
which samples and sensors the filter uses, and the operating mode."""

from adaptnav.structure.gate import GatePolicy
from adaptnav.structure.policy import Decision, StructurePolicy, Verdict

POLICIES = {"gate": GatePolicy}
"""Structure policies by the name the configuration gives (``structure = "gate"``)."""

__all__ = ["POLICIES", "Decision", "GatePolicy", "StructurePolicy", "Verdict"]
