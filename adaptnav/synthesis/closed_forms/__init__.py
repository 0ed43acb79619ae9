"""The book's closed forms in their corrected versions, each with its validity condition.

Grouped by chapter: single sensors (ch. 3, 6-8), sensor pairs by region (ch. 9-10), memory mode
(ch. 5), initial segments (§6.2, §9.2), sampled data (§11.2) and criticality (§6.5, §12.4).
Where the printed formula needed a correction, the result names it in its ``corrected`` field.
"""

from adaptnav.synthesis.closed_forms.memory import memory_a_priori, memory_known_history, memory_known_initial
from adaptnav.synthesis.closed_forms.mistuning import (
    damping_band,
    damping_ratio,
    fixed_tuned_variance,
    kappa_squared,
    mistuning_band,
    mistuning_ratio,
    two_setting_coverage,
)
from adaptnav.synthesis.closed_forms.pairs import (
    PositionVelocityOptimum,
    astro_velocity,
    position_accelerometer,
    position_astro,
    position_gyro,
    position_velocity,
    position_velocity_exponents,
    position_velocity_optimum,
    two_position_meters,
)
from adaptnav.synthesis.closed_forms.result import ClosedForm
from adaptnav.synthesis.closed_forms.sampled import sampled_predictor
from adaptnav.synthesis.closed_forms.single import (
    astro_inertial,
    butterworth_coefficients,
    dead_reckoning,
    integrator_chain,
    position_meter,
    position_meter_acceleration,
    position_meter_exact,
    undamped_schuler,
    velocity_meter,
)
from adaptnav.synthesis.closed_forms.transient import (
    position_initial_segment,
    position_velocity_initial_segment,
)

__all__ = [
    "ClosedForm",
    "PositionVelocityOptimum",
    "astro_inertial",
    "astro_velocity",
    "butterworth_coefficients",
    "damping_band",
    "damping_ratio",
    "dead_reckoning",
    "fixed_tuned_variance",
    "integrator_chain",
    "kappa_squared",
    "memory_a_priori",
    "memory_known_history",
    "memory_known_initial",
    "mistuning_band",
    "mistuning_ratio",
    "position_accelerometer",
    "position_astro",
    "position_gyro",
    "position_initial_segment",
    "position_meter",
    "position_meter_acceleration",
    "position_meter_exact",
    "position_velocity",
    "position_velocity_exponents",
    "position_velocity_initial_segment",
    "position_velocity_optimum",
    "sampled_predictor",
    "two_position_meters",
    "two_setting_coverage",
    "undamped_schuler",
    "velocity_meter",
]
