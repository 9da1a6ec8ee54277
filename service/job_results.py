"""A finished job's result, per job type: the solver's summary (solver/summaries.py) and what the
worker adds (where g(p_pre) came from, cache hits, parts). Declared once; the worker writes these,
the report reads them (``stored_as`` types a stored row's JSON). The leaves are
``final`` so that a key's presence tells them apart."""

from __future__ import annotations

from typing import Any, NotRequired, TypeVar, cast, final

from typing_extensions import TypedDict

from solver.summaries import (
    AnalysisSummary,
    CalibrationSummary,
    ClassicalSummary,
    PredictionSummary,
    SolutionSummary,
    SweepSummary,
    SwitchedSummary,
)


class JobExtras(TypedDict, total=False):
    """What the worker adds to every gait job's result."""

    preop_start: str
    """Where g(p_pre) came from: 'stored solution', 'kinematic guess', 'patient homotopy from …'."""
    cache_hits: int
    cached_solutions_available: int
    solve_wall_s: float
    attempts: int
    """Deliveries of the job's task (more than one after a worker died)."""
    parts: int
    """Worker tasks a fanned-out job ran in (worker/fanout.py)."""
    parts_wall_s: list[float | None]
    parts_points: list[int]


@final
class PreopResult(SolutionSummary, JobExtras):
    pass


@final
class PredictResult(PredictionSummary, JobExtras):
    pass


@final
class AnalysisResult(AnalysisSummary, JobExtras):
    """A worst case or a best treatment."""


@final
class ClassicalResult(ClassicalSummary, JobExtras):
    pass


@final
class SweepJobResult(SweepSummary, JobExtras):
    pass


@final
class CalibrateResult(CalibrationSummary, JobExtras):
    pass


@final
class SwitchedResult(SwitchedSummary, JobExtras):
    pass


@final
class Failed(JobExtras):
    """A job that failed before its solver ran (e.g. the homotopy to the plan)."""

    status: str
    reason: str


@final
class JobMessage(TypedDict):
    """A finished job's last words in its ``progress`` field."""

    message: str
    elapsed_s: NotRequired[float]


@final
class PartInput(TypedDict):
    """What one part of a fanned-out multi-start search is given: its upper-level start (solver
    units), kept in the part's row."""

    start: list[float]


@final
class FannedOut(TypedDict):
    """The parent's answer when the job runs in parts: nothing to store yet."""

    fanned_out: int


JobResult = (PreopResult | PredictResult | AnalysisResult | ClassicalResult | SweepJobResult | CalibrateResult
             | SwitchedResult)

ResultT = TypeVar("ResultT", PredictResult, AnalysisResult, SweepJobResult, ClassicalResult, CalibrateResult,
                   SwitchedResult)


def stored_as(kind: type[ResultT], stored: dict[str, Any] | None) -> ResultT:
    """A stored result (JSON from the database) as its type's ``kind`` (no check: it was written as one)."""
    return cast(ResultT, stored or {})
