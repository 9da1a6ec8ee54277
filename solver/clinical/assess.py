"""One gait's clinical picture: each side's cycle, the spatiotemporal parameters (model gaits),
the gait profile and every clinical measure against a speed group of the normative set."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from ..measured.gait import MeasuredGait
from ..model.patient import PatientModel
from ..ocp.solution import GaitSolution
from .cycle import SideCycle, measured_cycles, solution_cycles
from .gait_profile import GaitProfile, gait_profile
from .measures import Change, Value, change, clinical_values
from .normative import NormativeSet, SpeedGroup, schwartz2008
from .spatiotemporal import Spatiotemporal, spatiotemporal
from .start_limit import Held, held_measures


@dataclass(frozen=True)
class ClinicalPicture:
    cycles: dict[str, SideCycle]
    timing: Spatiotemporal | None
    profile: GaitProfile
    values: dict[str, Value]
    group: SpeedGroup
    held: dict[str, Held] = field(default_factory=dict)
    """Keys of ``values`` the model holds at the limit of (7.19) rather than predicts (start_limit.py)."""

    def changes(self, other: ClinicalPicture) -> dict[str, Change]:
        """Each measure of ``other`` against this one (today), where both have it."""
        return {k: change(v, other.values[k]) for k, v in self.values.items() if k in other.values}


def speed_group(sol: GaitSolution, model: PatientModel, norms: NormativeSet | None = None) -> SpeedGroup:
    """The normative group nearest to this gait's dimensionless speed."""
    return (norms or schwartz2008()).group_for(spatiotemporal(sol, model).dimensionless_speed)


def of_solution(sol: GaitSolution, model: PatientModel, group: SpeedGroup,
                norms: NormativeSet | None = None) -> ClinicalPicture:
    norms = norms or schwartz2008()
    cycles, timing = solution_cycles(sol), spatiotemporal(sol, model)
    profile = gait_profile(cycles, norms, group)
    values = clinical_values(cycles, profile, norms, group, timing)
    return ClinicalPicture(cycles, timing, profile, values, group, held_measures(sol, model, values, cycles))


def measure_values(model: PatientModel, group: SpeedGroup) -> Callable[[GaitSolution], dict[str, float]]:
    """A solution → every clinical measure (``MEASURES``' keys) and the cadence: what a sensitivity
    of the clinical picture differentiates."""
    norms = schwartz2008()

    def values(sol: GaitSolution) -> dict[str, float]:
        pic = of_solution(sol, model, group, norms)
        assert pic.timing is not None
        return {k: v.value for k, v in pic.values.items()} | {"cadence_steps_min": pic.timing.cadence_steps_min}

    return values


def of_measured(gait: MeasuredGait, group: SpeedGroup, norms: NormativeSet | None = None) -> ClinicalPicture:
    norms = norms or schwartz2008()
    cycles = measured_cycles(gait)
    profile = gait_profile(cycles, norms, group)
    return ClinicalPicture(cycles, None, profile, clinical_values(cycles, profile, norms, group), group)
