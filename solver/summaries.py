"""The JSON form of every result the solver hands to its callers (the CLI prints it, the worker
stores it as a job's result, the report reads it), declared once as TypedDicts. Values in a
parameter's unit (degrees for angles) carry ``_deg`` in their name; ``p`` of an evaluation or a
start is in solver units."""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum
from typing import Annotated, Any, NotRequired, Required

from pydantic import Field
from typing_extensions import TypedDict

Checks = dict[str, float | bool]
"""A physical check's measured value or pass flag, by name (ocp/physics_checks.py)."""


class UpperLevel(StrEnum):
    """Which upper level produced an answer (a start's ``method``, an analysis's, a job's)."""

    gradient = "gradient"
    bobyqa = "bobyqa"
    gradient_then_bobyqa = "gradient, then bobyqa"
    """The gradient's answer was doubted (the start's ``method_note`` says why, gradient.NoteKind:
    its gradients disagreed with the values, a step reached no gait or no gradient, several local
    optima); BOBYQA then ran as it would alone, and its answer is the start's."""


class ProgressEvent(TypedDict, total=False):
    """One report of a long computation, as every ``progress`` callback gets it; a job's
    ``progress`` field is the last one, with ``elapsed_s``."""

    stage: Required[str]
    """preop, patient_homotopy, homotopy, approach, bobyqa, gradient, sweep, classical,
    calibration, switched, sensitivity or build."""
    message: Required[str]
    step: int
    steps: int
    fraction: float
    """Of the way along a homotopy, 0 → 1."""
    p_deg: list[float]
    objective: float
    point: int
    index: int
    points: int
    p: list[float]
    value: float
    evaluation: int
    start: int
    best: float
    iteration: int
    of: int
    gamma: float
    elapsed_s: float


Progress = Callable[[ProgressEvent], None]
"""Where a long computation reports (a job's progress, the CLI's stderr)."""


class AssessmentSummary(TypedDict):
    """φ of the upper level (bilevel/assessment.py)."""

    name: str
    unit: str
    description: str
    worse: str
    """'higher' or 'lower'."""


class SolutionSummary(TypedDict):
    """One solution of the gait OCP (7.32) (ocp/solution.py)."""

    status: str
    reason: str
    p_deg: list[float]
    parameters: list[str]
    objective: float
    T1: float
    T2: float
    T2_minus_T1: float
    effort: float
    iterations: int
    wall_s: float
    max_constraint_violation: float
    checks: Checks


class HomotopyStep(TypedDict):
    """One solve of the parameter homotopy (homotopy/continuation.py)."""

    p_deg: list[float]
    status: str
    reason: str
    objective: float
    iterations: int
    wall_s: float
    halvings: int


class HomotopySummary(TypedDict):
    """The parameter homotopy of Section 6.4 (homotopy/continuation.py)."""

    status: str
    reason: str
    solves: int
    folds: int
    wall_s: float
    steps: list[HomotopyStep]


class PredictionSummary(SolutionSummary):
    """g(p_nom) reached from g(p_pre) (homotopy/patient_gait.py)."""

    preop: SolutionSummary
    homotopy: HomotopySummary | None
    homotopy_solves: int


class _EvaluationOutcome(TypedDict):
    index: int
    """Its place among all the upper level's evaluations (from 1)."""
    start: int
    """The start it belongs to (from 0)."""
    value: float
    """φ(g(p)), the upper level's assessment."""
    objective: float
    status: str
    reason: str
    route: str
    """How the lower level was reached: 'memory' (already solved), 'warm', 'homotopy', 'failed'."""
    homotopy_solves: int
    iterations: int
    wall_s: float


class Evaluation(_EvaluationOutcome):
    """One upper-level evaluation: the lower level at p (solver units) and its assessment;
    ``gradient`` dφ/dp where the gradient method asked for it."""

    p: list[float]
    gradient: list[float] | None


class _StartOutcome(TypedDict):
    value_best: float
    evaluations: int
    nlopt_result: str
    status: str
    reason: str
    method: Annotated[UpperLevel, Field(description="The upper level that found this start's answer.")]
    method_note: Annotated[str, Field(description="Why the gradient's answer was doubted (its gradients disagreed "
                                                  "with the values, a step reached no gait or no gradient, or the "
                                                  "search kept finding better points than its answers); '' if it "
                                                  "was not.")]


class Start(_StartOutcome):
    """One start of the upper level (bilevel/training.py), p in solver units; ``solution`` (not
    JSON) is g at the start's answer, dropped from the summary."""

    start: list[float]
    p_best: list[float]
    solution: NotRequired[Any]


class SearchSummary(TypedDict):
    """The multi-start upper level (bilevel/training.py ``MultiStartResult``)."""

    status: str
    reason: str
    assessment: AssessmentSummary
    sense: str
    p_best: list[float]
    value_best: float
    agree: bool
    starts: list[Start]
    evaluations: list[Evaluation]
    lower_level_solves: int
    lower_level_failures: int
    """Of ``lower_level_solves``, those whose lower level could not be solved (no evaluation records them)."""
    upper_level_evaluations: int
    homotopy_solves: int
    wall_s: float
    method: UpperLevel


class AnalysisEvaluation(_EvaluationOutcome):
    """An evaluation as the analysis reports it: p and the gradient per unit of each parameter."""

    p_deg: list[float]
    gradient_per_unit: dict[str, float] | None


class AnalysisStart(_StartOutcome):
    start_deg: list[float]
    p_best_deg: list[float]


class SensitivitySummary(TypedDict):
    """d/dp at one solution, per unit of each parameter (ocp/sensitivity.py ``summarise``):
    ``per_unit`` maps 'objective' and every clinical measure to parameter → derivative; ``phi``
    is dφ/dp of the analysis's assessment φ (the objective's when φ is the objective)."""

    p_deg: Annotated[list[float], Field(description="Where: p in each parameter's unit (degrees for angles).")]
    per_unit: Annotated[dict[str, dict[str, float]], Field(
        description="Every assessment ('objective' among them) and clinical measure → parameter → its derivative "
                    "per unit of the parameter (per degree for angles).")]
    phi: NotRequired[Annotated[dict[str, float], Field(
        description="Parameter → dφ/dp of the analysis's own assessment φ (absent before 2026-12-24).")]]
    nearly_active: Annotated[int, Field(
        description="Inequalities neither clearly active nor clearly inactive: where nonzero, the active set may "
                    "change near p and the derivatives may hold on one side only.")]
    kkt_residual: Annotated[float, Field(description="Relative residual of the linear solve behind the derivatives.")]


class AnalysisSensitivity(TypedDict):
    """What ``bilevel.worst_case.analysis_sensitivity`` adds to an analysis's result."""

    sensitivity: dict[str, SensitivitySummary]
    sensitivity_errors: NotRequired[dict[str, str]]


class AnalysisSummary(TypedDict):
    """A worst case (``p_worst_deg``, ``phi_worst``, ``worst_solution``) or a best treatment
    (``p_best_deg``, ``phi_best``, ``best_solution``) (bilevel/worst_case.py)."""

    analysis: str
    status: str
    reason: str
    assessment: AssessmentSummary
    parameters: list[str]
    units: list[str]
    box_deg: list[list[float]]
    p_preop_deg: list[float]
    p_nominal_deg: list[float] | None
    p_worst_deg: NotRequired[list[float] | None]
    phi_worst: NotRequired[float]
    worst_solution: NotRequired[SolutionSummary | None]
    p_best_deg: NotRequired[list[float] | None]
    phi_best: NotRequired[float]
    best_solution: NotRequired[SolutionSummary | None]
    phi_preop: float
    phi_nominal: float
    verdict: str
    margin: float
    starts_agree: bool | None
    starts: list[AnalysisStart]
    method: Annotated[UpperLevel | None, Field(
        description="The upper level that found the answer (the best start's; each start's is in 'starts'). "
                    "Results stored before 2026-12-24 may join the starts' labels.")]
    lower_level_solves: Annotated[int, Field(
        description="Upper-level evaluations that needed a solve of the gait OCP, those that found no gait "
                    "included (the others came from memory).")]
    lower_level_failures: NotRequired[Annotated[int, Field(
        description="Of lower_level_solves, those that found no gait (absent before 2026-12-24).")]]
    upper_level_evaluations: int
    approach_solves: int
    homotopy_solves: int
    evaluations: list[AnalysisEvaluation]
    wall_s: float
    sensitivity: NotRequired[Annotated[dict[str, SensitivitySummary], Field(
        description="Role → the sensitivities there: 'nominal' (the search's start: the plan, or a best "
                    "treatment's box centre) and 'worst' or 'best' (the answer).")]]
    sensitivity_errors: NotRequired[Annotated[dict[str, str], Field(
        description="Role → why its sensitivities could not be computed; only where one failed (the answer "
                    "does not depend on them).")]]
    jump_near_answer: NotRequired[Annotated[str, Field(
        description="Where φ jumps beside the answer (the model has more than one gait there and the answer "
                    "depends on which one the search followed), in words; '' if it does not (absent before "
                    "2026-12-24).")]]


class TrainingSummary(TypedDict):
    """The Training Approach's worst case beside the classical one."""

    status: str
    reason: str
    p_worst_deg: NotRequired[list[float] | None]
    phi_worst: NotRequired[float]
    phi_preop: float
    phi_nominal: float
    lower_level_solves: int
    lower_level_failures: NotRequired[int]
    homotopy_solves: int
    verdict: str
    method: NotRequired[UpperLevel | None]
    """The upper level that found the worst case."""


class ClassicalSummary(TypedDict):
    """The classical robust OCP (6.7) and its gap to the Training Approach (bilevel/classical.py)."""

    analysis: str
    status: str
    reason: str
    parameters: list[str]
    box_deg: list[list[float]]
    p_nominal_deg: list[float]
    training: TrainingSummary
    feasible: bool | None
    wall_s: float
    scenarios_deg: NotRequired[list[list[float]]]
    objective: NotRequired[float | None]
    T1: NotRequired[float | None]
    T2: NotRequired[float | None]
    iterations: NotRequired[int]
    max_constraint_violation: NotRequired[float]
    shared_initial_state: NotRequired[bool]
    phi_classical: NotRequired[float | None]
    phi_training_worst: NotRequired[float]
    gap_to_training: NotRequired[float]
    prop_6_2_holds: NotRequired[bool]


class SweepPoint(TypedDict):
    """One grid point of a sweep (bilevel/sweep.py): ``p`` in solver units while it is solved, in
    the parameters' units in a summary."""

    index: int
    """Position in the grid's walk (Box.grid order)."""
    p: list[float]
    value: float
    objective: float
    status: str
    reason: str
    route: str
    iterations: int
    wall_s: float


class SweepWorst(TypedDict):
    p: list[float]
    value: float


class SweepSummary(TypedDict):
    """φ(g(p)) on a grid of the box (bilevel/sweep.py)."""

    status: str
    reason: str
    assessment: AssessmentSummary
    points_per_axis: int
    wall_s: float
    phi_preop: float
    homotopy_solves: int
    worst: SweepWorst | None
    points: list[SweepPoint]


class Spatiotemporal(TypedDict):
    """Per side (left, right), s and % of the cycle; None where a recording does not show it."""

    step_time_s: dict[str, float | None]
    stride_time_s: dict[str, float | None]
    stance_percent: dict[str, float | None]


class MeasuredGaitSummary(Spatiotemporal):
    """What a gait-lab recording holds (measured/gait.py), as the API lists it."""

    source: str
    duration_s: float
    samples: int
    channels: list[str]
    cycles: dict[str, int]
    cycles_with_gaps_left_out: int
    cycles_with_unordered_events_left_out: NotRequired[int]
    """Cycles in which the other foot did not strike exactly once (an event missing or mislabelled)."""
    events: int
    events_outside_recording: NotRequired[int]
    """Events before the first sample or after the last, which no cycle uses."""


class GaitCyclesSummary(Spatiotemporal):
    """Each side's mean curves on its own cycle (0–100 %), degrees with clinical signs."""

    percent_of_cycle: list[float]
    curves_deg: dict[str, list[float]]
    cycles: dict[str, int]


class CalibrationSummary(TypedDict):
    """The fit of patient parameters to a measured gait (calibration/fit.py)."""

    status: str
    reason: str
    fit: list[str]
    start: dict[str, float]
    fitted: dict[str, float]
    box: dict[str, list[float]]
    rms_deg: dict[str, float]
    rms_start_deg: dict[str, float]
    max_difference_deg: dict[str, float]
    at_range_edge: list[str]
    step_times: dict[str, dict[str, float | None]]
    """Per side, the measured and the model's step time in s (calibration/misfit.py)."""
    misfit: float
    poor_fit: bool
    poor_fit_because: list[str]
    """Each limit the fit exceeds, in words (calibration/misfit.py ``poor_fit_because``)."""
    poor_fit_threshold_deg: float
    message: str
    lower_level_solves: int
    upper_level_evaluations: int
    wall_s: float
    calibrated_patient: dict[str, Any] | None
    """The calibrated patient in the patient JSON form (model/patient_json.py)."""
    evaluations: NotRequired[list[Evaluation]]


class SwitchedIteration(TypedDict):
    """One NLP of the switched homotopy (switched/homotopy.py): what Fig. 7.5 plots, and the NLP's size."""

    gamma: float
    intervals: int
    nlp_variables: int
    nlp_constraints: int
    status: str
    iterations: int
    objective: float
    max_fractional_alpha: float
    max_fractional_theta: float
    refined: int
    build_s: float
    solve_s: float
    retried_after: str
    """IPOPT's status of the adaptive-barrier attempt, when the monotone retry solved this NLP."""


class SwitchedTrajectory(TypedDict):
    grid: list[float]
    modes: list[int]
    alpha: list[list[float]]
    theta: list[list[float]]
    states: list[list[float]]
    states_after: list[list[float]]
    controls: list[list[float]]
    t_f: float


class SwitchedSummary(TypedDict):
    """The switched walker of Section 7.1 (problems/switched_walker.py)."""

    status: str
    reason: str
    t_f: float
    t_f_thesis: float
    objective: float
    effort: float
    switches: int
    steps: int
    mode_sequence: list[int]
    max_fractional_alpha: float
    max_fractional_theta: float
    homotopy_iterations: int
    iterations: list[SwitchedIteration]
    checks: Checks
    wall_s: float
    trajectory: NotRequired[SwitchedTrajectory]
    model: NotRequired[str]
