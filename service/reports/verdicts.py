"""The report's first sentence, with its numbers: one verdict per job type, dispatched from the
job types' declaration (service/job_types.py; switched_gait has its own, reports/switched.py)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from solver.bilevel.assessment import gait_assessments
from solver.calibration.misfit import POOR_FIT_LARGEST_DEG, POOR_FIT_STEP_TIME, stored_poor_fit_because
from solver.homotopy.continuation import PAST_A_FOLD

from ..job_results import AnalysisResult, CalibrateResult, ClassicalResult, PredictResult, SweepJobResult, stored_as
from ..job_types import JOB_TYPES, JobType
from .content import (
    PARAMETER_WORDS,
    ReportInput,
    box_words,
    deg,
    edge_words,
    intervention_of,
    named,
    num,
    overcorrected,
)

_ASSESSMENTS = [a.describe() for a in gait_assessments().values()]


def _phi(spec: dict[str, Any]) -> str:
    what = spec.get("assessment", "objective")
    return "φ" if what == "objective" else what.replace("_", " ")


def _value(spec: dict[str, Any], v: Any) -> str:
    """An assessment's value with its unit: '0.276' (φ), '0.798 m/s', '31.2°'."""
    what = spec.get("assessment", "objective")
    unit = next((c["unit"] for c in _ASSESSMENTS if c["name"] == what), "1")
    return num(v) + {"1": "", "deg": "°"}.get(unit, f" {unit}")


def _by(spec: dict[str, Any]) -> str:
    """What a verdict is 'by': the model's cost, or the model's walking speed, …"""
    what = spec.get("assessment", "objective")
    return "the model's cost" if what == "objective" else f"the model's {what.replace('_', ' ')}"


def extreme_words(spec: dict[str, Any]) -> dict[str, str]:
    """What makes the worst case worst and the best treatment best: 'highest φ', 'lowest walking speed'."""
    what = spec.get("assessment", "objective")
    higher_is_worse = next((c["worse"] == "higher" for c in _ASSESSMENTS if c["name"] == what), True)
    name = _phi(spec)
    return {"worst": f"{'highest' if higher_is_worse else 'lowest'} {name}",
            "best": f"{'lowest' if higher_is_worse else 'highest'} {name}"}


def criterion(spec: dict[str, Any]) -> str:
    """What a recommendation is judged by, in words."""
    objective = spec.get("assessment", "objective") == "objective"
    return _by(spec) + (" φ (the objective of its optimal control, not a clinical measure)" if objective else "")


def _worst_case(r: ReportInput, spec: dict[str, Any], names: Any) -> str | None:
    res = stored_as(AnalysisResult, r.result)
    phi, v, pre = _phi(spec), res.get("phi_worst"), res.get("phi_preop")
    where = f"within {box_words(spec)} (at {named(res.get('p_worst_deg'), names)}: {phi} = {_value(spec, v)})"
    by = criterion(spec)
    caveat = (_caveat(res) + f" “Worst” means the {extreme_words(spec)['worst']} in the range; clinically that "
              "gait may be better than the plan's (compare their columns below).")
    if res.get("verdict") == "recommended":
        return (f"Recommended by {_by(spec)} alone, not by a clinical judgement: judged by {by}, even the worst "
                f"outcome the search found {where} is better than today's model gait ({phi} = {_value(spec, pre)})."
                f"{caveat}")
    if res.get("verdict") == "not recommended":
        return (f"Not recommended by {_by(spec)} alone: judged by {by}, the worst outcome the search found "
                f"{where} is not better than today's model gait ({phi} = {_value(spec, pre)})"
                f"{_plan_against_today(spec, res)}.{caveat} A best-treatment analysis or a sweep over the range "
                "shows which outcomes would still improve on today.")
    return f"Undetermined: the worst outcome {where} could not be compared with today's model gait."


def _plan_against_today(spec: dict[str, Any], res: AnalysisResult) -> str:
    """'; as planned … is worse than today's too' where the plan itself does not improve on today."""
    plan, pre = res.get("phi_nominal"), res.get("phi_preop")
    if not isinstance(plan, (int, float)) or not isinstance(pre, (int, float)):
        return ""
    higher_is_worse = extreme_words(spec)["worst"].startswith("highest")
    worse = plan >= pre if higher_is_worse else plan <= pre
    return (f"; even as planned ({_phi(spec)} = {_value(spec, plan)}) it is not better than today's" if worse else
            f"; as planned ({_phi(spec)} = {_value(spec, plan)}) it is better")


def _caveat(res: AnalysisResult) -> str:
    """What a bilevel verdict is not: a clinical judgement, or (with one start) a global search."""
    jump = res.get("jump_near_answer") or ""
    return ((f" Fragile: {jump}." if jump else "")
            + " This is the model's judgement, not a clinical one: see the clinical measures below."
            + (" One search start only (see How sure)." if len(res.get("starts") or []) < 2 else ""))


def _best_treatment(r: ReportInput, spec: dict[str, Any], names: Any) -> str | None:
    res = stored_as(AnalysisResult, r.result)
    margin = res.get("margin")
    worse = isinstance(margin, (int, float)) and margin < 0
    plan = r.outcomes.get("nominal")  # present only where it is the plan's own gait (load.py)
    iv, p = intervention_of(r), res.get("p_best_deg")
    edge = iv is not None and p is not None and bool(edge_words(iv, p)) and overcorrected(iv, p)
    return (f"The best intervention within {box_words(spec)}, judged by {criterion(spec)}, is "
            f"{named(p, names)}"
            + (" — at the edge of the range, an over-correction into hyperextension the model does not penalise: "
               "not a target (see How sure)" if edge else "")
            + f": {_phi(spec)} = {_value(spec, res.get('phi_best'))}, against "
            f"today's model gait's {_value(spec, res.get('phi_preop'))}"
            + (f" and the plan's ({named(plan.p_deg, names)}) {_value(spec, res.get('phi_nominal'))}."
               if plan is not None else ".")
            + (f" Even this one is worse than today's gait by {_by(spec)}: the search found no treatment in the "
               "range that improves on today by this measure." if worse else "") + _caveat(res))


def _predict(r: ReportInput, spec: dict[str, Any], names: Any) -> str | None:
    nom, pre = r.outcomes.get("nominal"), r.outcomes.get("preop")
    if nom is None or pre is None:
        return None
    return (f"As planned ({named(nom.p_deg, names)}), the model's cost φ of the predicted gait (the objective of "
            f"its optimal control, not a clinical measure) is {num(nom.objective)} against today's model gait's "
            f"{num(pre.objective)}: {'lower (cheaper for the model)' if nom.objective < pre.objective else 'higher'}."
            f"{_fold_on_the_way(stored_as(PredictResult, r.result), names)}"
            " The clinical measures below say what changes.")


def _fold_on_the_way(res: PredictResult, names: Any) -> str:
    """' Fragile: …' where the homotopy to the plan passed a fold (``HomotopyResult.folds``): the
    gait of today's branch ended there, and the prediction is the gait of another branch."""
    hom = res.get("homotopy")
    if not hom or not hom.get("folds"):
        return ""
    at = [st["p_deg"] for st in hom.get("steps", []) if st.get("reason", "").startswith(PAST_A_FOLD)]
    if not at:
        return ""
    return (f" Fragile: on the way from today's gait to the plan, the gait the model followed ended before "
            f"{named(at[0], names)}, and the prediction continues on another one, so a plan near there may "
            "predict a quite different gait.")


def _preop(r: ReportInput, spec: dict[str, Any], names: Any) -> str | None:
    pre = r.outcomes.get("preop")
    if pre is None:
        return None
    return (f"Today's gait as the model predicts it ({named(pre.p_deg, names)}): one gait cycle takes "
            f"{pre.T2:.2f} s; the model's cost φ = {num(pre.objective)}.")


def _sweep(r: ReportInput, spec: dict[str, Any], names: Any) -> str | None:
    res = stored_as(SweepJobResult, r.result)
    pts = [q for q in res.get("points", []) if q.get("status") == "success"]
    if not pts:
        return None
    lo, hi = min(pts, key=lambda q: q["value"]), max(pts, key=lambda q: q["value"])
    failed = len(res.get("points", [])) - len(pts)
    what = "the model's cost φ (not a clinical measure)" if spec.get("assessment", "objective") == "objective" \
        else f"the model's {_phi(spec)}"
    return (f"Over {len(pts)} outcomes of the operation within {box_words(spec)}, {what} ranges from "
            f"{num(lo['value'])} (at {named(lo['p'], names)}) to {num(hi['value'])} (at {named(hi['p'], names)}); "
            f"today's model gait: {num(res.get('phi_preop'))}"
            + (f"; {failed} point{'s' if failed != 1 else ''} could not be solved." if failed else "."))


def _classical(r: ReportInput, spec: dict[str, Any], names: Any) -> str | None:
    res = stored_as(ClassicalResult, r.result)
    if res.get("feasible") is False:
        return ("Without adapting to the result (classical robust approach) no single gait is feasible over "
                f"{box_words(spec)}; the Training Approach's worst case is φ = {num(res.get('phi_training_worst'))}.")
    return (f"If the patient could not adapt (classical robust approach) the worst case over {box_words(spec)} "
            f"would be φ = {num(res.get('phi_classical'))}; adapting (Training Approach) it is "
            f"φ = {num(res.get('phi_training_worst'))}: a gap of {num(res.get('gap_to_training'))}.")


def _calibrate(r: ReportInput, spec: dict[str, Any], names: Any) -> str | None:
    res = stored_as(CalibrateResult, r.result)
    start = res.get("start") or {}
    fitted = "; ".join(f"{PARAMETER_WORDS.get(n, n)} {deg([start.get(n)], [n])} before → {deg([v], [n])} fitted"
                       for n, v in (res.get("fitted") or {}).items())
    rms, before = res.get("rms_deg") or {}, res.get("rms_start_deg") or {}
    worst = max(rms.values()) if rms else None
    was = f" (before calibration {num(max(before.values()), 3)}°)" if before else ""
    what = ("Fitted values are model parameters that reproduce how the joints move in walking, not "
            "measurements of a fixed deformity.")
    because = "; ".join(stored_poor_fit_because(res))
    if because:
        return (f"Poor fit: the model cannot reproduce this child's measured gait — even with {fitted}: {because} "
                f"(largest RMS {num(worst, 2)}°{was}); predictions from this model deserve less trust. " + what)
    return (f"Calibrated: {fitted}. The model's hip and knee flexion now lie within {num(worst, 2)}° RMS of the "
            f"measured gait on each side's cycle{was}, within {POOR_FIT_LARGEST_DEG:g}° everywhere, and its step "
            f"times within {100 * POOR_FIT_STEP_TIME:.0f} %; beyond any of these, or "
            f"{num(res.get('poor_fit_threshold_deg'), 2)}° RMS, the fit would be called poor. {what}")


Verdict = Callable[[ReportInput, dict[str, Any], Any], str | None]
"""(the job, its intervention's spec, the parameters' names) → the sentence; each reads its type's result."""
VERDICTS: dict[JobType, Verdict] = {
    JobType.worst_case: _worst_case, JobType.best_treatment: _best_treatment, JobType.predict: _predict,
    JobType.preop: _preop, JobType.sweep: _sweep, JobType.classical: _classical, JobType.calibrate: _calibrate,
}
assert set(VERDICTS) | {JobType.switched_gait} == set(JOB_TYPES), "every job type has a verdict"


def verdict(r: ReportInput) -> str:
    """The one sentence that comes first, with its numbers."""
    if r.state == "failed":
        return f"The analysis failed: {r.error or 'no reason recorded'}."
    if r.state != "succeeded":
        return f"The analysis is {r.state}: {(r.result or {}).get('message', 'the report appears when it finishes')}."
    said = VERDICTS[JobType(r.type)](r, r.intervention or {}, r.model.get("parameters"))
    return said or f"The {JOB_TYPES[JobType(r.type)].words} finished."
