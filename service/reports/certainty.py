"""How sure a bilevel answer is, in words: how many starts of which upper-level method ran and whether they agree,
the spread of the local answers they found, and whether the worst (or best) point lies on the
edge of the uncertainty set Ω_p, where a larger inaccuracy could do worse."""

from __future__ import annotations

import math

from solver.bilevel.gradient import NoteKind
from solver.bilevel.training import AT_EVALUATION_LIMIT
from solver.clinical.assess import ClinicalPicture
from solver.clinical.measures import MEASURES, Better, Measure
from solver.model.intervention import Intervention
from solver.model.parameters import BY_NAME
from solver.summaries import UpperLevel

from ..job_results import AnalysisResult, stored_as
from .clinical import Clinical
from .content import PARAMETER_WORDS, ReportInput, edge_words, named, num, overcorrected, true_minus

METHOD_WORDS: dict[str, str] = {
    UpperLevel.gradient: "a search guided by how the gait changes with each parameter (the gradient method)",
    UpperLevel.bobyqa: "a search by trial points alone (BOBYQA, the thesis's method)",
    UpperLevel.gradient_then_bobyqa: "a search guided by how the gait changes with each parameter (the gradient "
                                     "method), then one by trial points alone (BOBYQA)",
}


def method_words(label: str) -> str:
    """``METHOD_WORDS`` of an upper level's label; results stored before ``UpperLevel`` joined the
    starts' labels ("gradient, gradient, then bobyqa")."""
    if label in METHOD_WORDS:
        return METHOD_WORDS[label]
    return METHOD_WORDS[UpperLevel.gradient_then_bobyqa if "then bobyqa" in label else UpperLevel.gradient]


NOTE_WORDS: dict[NoteKind, str] = {
    NoteKind.not_smooth: "the gradients disagreed with the values (the gait's constraints switch there, or the gait "
                         "changes to another of its possible forms)",
    NoteKind.unconfirmed: "the gradients disagreed with the values over a step, and the check could not tell whether "
                          "the gait's constraints switch there or the outcome merely curves",
    NoteKind.stopped: "a step of the gradient search reached no gait, or the gait's derivatives could not be computed",
    NoteKind.several_optima: "the gradient search kept coming upon better points than the ones it settled on (the "
                             "outcome has several local optima in the range)",
}
"""How the report says each kind of a gradient search's note (gradient.NoteKind)."""


def how_sure(r: ReportInput) -> list[str]:
    """Sentences for the worst-case and best-treatment analyses (empty for the others)."""
    res = stored_as(AnalysisResult, r.result)
    if r.state != "succeeded" or r.type not in ("worst_case", "best_treatment") or not r.intervention:
        return []
    iv = Intervention.from_spec(r.intervention, r.model.get("parameters", []))
    worst = r.type == "worst_case"
    starts = res.get("starts") or []
    values = [s["value_best"] for s in starts if isinstance(s.get("value_best"), (int, float))
              and math.isfinite(s["value_best"])]
    method = method_words(str(res.get("method") or UpperLevel.bobyqa))
    space = "the range of outcomes the operation may have" if worst else "the range of treatments"
    failures = res.get("lower_level_failures", 0)
    solved, assessed = res.get("lower_level_solves", 0) - failures, res.get("upper_level_evaluations", 0)
    counts = (f"{assessed} point{'s' if assessed != 1 else ''} assessed, "
              + ("every one from gaits solved before" if not solved else
                 f"{solved} gait{'s' if solved != 1 else ''} solved for {'them' if assessed != 1 else 'it'}"
                 + (", the others' found before" if solved < assessed else "")))
    searches = "One search" if len(starts) == 1 else f"{len(starts)} searches from different starting points"
    out = [f"{searches} explored {space} ({counts}); the answer came from {method}" + (
               "." if len(starts) < 2 else
               "; they agree on it." if res.get("starts_agree") else
               f"; they found different local answers, from {num(min(values))} to {num(max(values))}: "
               "the search may not have found the global one.")]
    if failures:
        out.append(f"At {failures} more point{'s' if failures != 1 else ''} the solver found no gait; the answer is "
                   "taken over the gaits it found.")
    for kind, words in NOTE_WORDS.items():
        notes = [s for s in starts if NoteKind.of(s.get("method_note") or "") == kind]
        if notes:
            on = any(s.get("method") == UpperLevel.gradient_then_bobyqa for s in notes)
            tail = (", and the search by trial points alone (BOBYQA) was run instead from "
                    f"{'its' if len(notes) == 1 else 'their'} start{'s' if len(notes) != 1 else ''}."
                    if on else
                    "; the gradient's answer was kept (option method 'gradient'), and it may not be the "
                    f"{'worst case' if worst else 'best treatment'}: method 'auto' or 'bobyqa' would search on.")
            out.append(f"In {'one search' if len(notes) == 1 else f'{len(notes)} searches'} {words}{tail}")
    limited = [st for st in starts if st.get("nlopt_result") == AT_EVALUATION_LIMIT]
    if limited:
        out.append(f"{'One search' if len(limited) == 1 else f'{len(limited)} searches'} stopped at its "
                   "limit of evaluations before it converged: the answer is the "
                   + ("worst gait found so far, and the true worst case may be worse."
                      if worst else "best gait found so far, and a better treatment may exist."))
    if len(starts) < 2:
        out.append("A single search finds a local answer; searches from more starting points (option starts) "
                   f"would show whether the range holds a {'worse' if worst else 'better'} one.")
    p = res.get("p_worst_deg") if worst else res.get("p_best_deg")
    if p is not None:
        edge = edge_words(iv, p)
        if edge and worst:
            out.append(f"The worst case lies on the edge of the uncertainty set ({'; '.join(edge)}): an operation "
                       "less accurate than assumed could turn out worse still; the analysis says nothing beyond it.")
        elif edge and overcorrected(iv, p):
            out.append(f"The best treatment lies on the edge of the range searched ({'; '.join(edge)}), at an "
                       "over-correction into hyperextension. The model does not penalise hyperextension (it has no "
                       "ligaments and no ankle), so its cost may keep falling beyond: this is not a target.")
        elif edge:
            out.append(f"The best treatment lies on the edge of the range searched ({'; '.join(edge)}): a wider "
                       "range might hold a better one.")
        else:
            out.append("The answer lies inside the uncertainty set, not on its edge.")
    # The search reaches every gait by continuation from its start's (worst_case.analyse): the plan's,
    # or for a best treatment's plan outside its range, the range's centre; or it takes one stored before.
    origin = "the planned gait" if worst or "nominal" in r.outcomes else "the gait at the search's start"
    at = [e for e in res.get("evaluations") or [] if p is not None and _same_p(e["p_deg"], p)]
    nominal = res.get("p_nominal_deg")
    if p is not None and at and all(e["route"] == "memory" for e in at) and not (
            nominal is not None and _same_p(nominal, p)):
        shown = ("one an earlier analysis of this patient had already found at that operation (reached by adapting "
                 "gradually from today's gait or from another operation's), reused rather than solved again")
    else:
        shown = f"one reached by adapting gradually from {origin} (the thesis's model of how the patient adapts, " \
                "Section 6.2)"
    out.append("After surgery the model could settle into more than one walking pattern near an answer. Shown is the "
               f"{shown}; another is possible, and the same operation predicted on its own, from today's gait, "
               "may reach it.")
    return out


def _same_p(a: list[float], b: list[float]) -> bool:
    return len(a) == len(b) and all(abs(x - y) < 1e-6 for x, y in zip(a, b, strict=True))


_SENSITIVE = (("walking_speed", "walking speed", "m/s", "+.3g"), ("gps", "the hip–knee GPS", "°", "+.2f"),
              ("knee_flexion_peak_swing_{side}", "peak {side} knee flexion in swing", "°", "+.2f"),
              ("knee_flexion_at_initial_contact_{side}", "{side} knee flexion at initial contact", "°", "+.2f"))
"""(measure key, words, unit, format) of the measures a sensitivity sentence names; angles to
hundredths of a degree, so that neighbouring numbers read alike (+1° beside +0.99° did not)."""
_MEASURE = {m.name: m for m in MEASURES}


def _measure(key: str) -> Measure | None:
    return _MEASURE.get(key) or _MEASURE.get(key.rsplit("_", 1)[0])


def _negligible(key: str, pers: list[dict[str, dict[str, float]]], spans: dict[str, float],
                clinical: Clinical | None) -> bool:
    """Whether the measure ``key`` changes by less than half its threshold across the whole range
    searched: by the straight-line estimate from every parameter's steepest derivative at any point
    the result has them for (``pers``: the plan's and the answer's), every parameter at once, and
    between the gaits the report shows (a measure that is not smooth, such as a peak that moves out
    of its search window, can change more than its derivatives say)."""
    m = _measure(key)
    if m is None or not any(spans.values()) or not pers:
        return False
    if any(n not in per.get(key, {}) for per in pers for n in spans):
        return False
    steepest = {n: max(abs(per[key][n]) for per in pers) for n in spans}
    if sum(steepest[n] * _step(n) * span for n, span in spans.items()) >= SMALL_SHARE * m.threshold:
        return False
    seen = [p.values[key].value for k, p in (clinical.pictures.items() if clinical else ())
            if k in ("nominal", "worst", "best") and key in p.values and math.isfinite(p.values[key].value)]
    return not seen or max(seen) - min(seen) < SMALL_SHARE * m.threshold


def _direction(key: str, change: float, picture: ClinicalPicture | None, negligible: bool) -> str:
    """' (better)', ' (worse)', ' (towards normal)' or ' (away from normal)' for a change of the
    measure ``key`` by ``change`` per step of a parameter, by its direction of better
    (solver/clinical/measures.py) and, for a measure best near normal, its value in ``picture``;
    ``NEGLIGIBLE`` where ``_negligible`` says so; '' where that is not known."""
    m = _measure(key)
    if m is None or change == 0:
        return ""
    if negligible:
        return NEGLIGIBLE
    if m.better == Better.toward_normal:
        v = picture.values.get(key) if picture is not None else None
        if v is None or v.normal is None or v.value == v.normal.mean:
            return ""
        return " (towards normal)" if (change > 0) == (v.value < v.normal.mean) else " (away from normal)"
    return " (better)" if (change > 0) == (m.better == Better.higher) else " (worse)"


NEGLIGIBLE = " (small by the straight-line estimate)"
SMALL_SHARE = 0.5
"""A change is ``NEGLIGIBLE`` below this share of its measure's threshold over the range: a 1:1 transfer of
a residual contracture over a 5° range (4.99° against a 5° threshold) is not small."""
KKT_RESIDUAL_DOUBT = 1e-6
"""A sensitivity's ``kkt_residual`` above which the report doubts its derivatives (a sound solve's is near 1e-15)."""


def _signed(v: float, spec: str) -> str:
    """A signed number with a true minus sign."""
    return true_minus(f"{v:{spec}}")


def _spans(r: ReportInput) -> dict[str, float]:
    """Parameter → how many of its steps (``_step``) the searched range spans."""
    if not r.intervention:
        return {}
    iv = Intervention.from_spec(r.intervention, r.model.get("parameters", []))
    return {n: (hi - lo) / _step(n) for n, (lo, hi) in zip(iv.parameters, iv.box, strict=True)}


def _residual_contracture(name: str) -> bool:
    """Whether the parameter is a knee's lower virtual bound b, the residual flexion contracture."""
    par = BY_NAME[name]
    return par.angle and par.path[1] == "lower" and str(par.path[0]).startswith("knee")


def _step(name: str) -> float:
    """The change of a parameter a sentence speaks of, in its unit: a degree, else its homotopy
    step (10 N·m of strength, 0.02 s/rad of damping, 2 cm of length), not one whole unit."""
    par = BY_NAME[name]
    return 1.0 if par.angle else par.step_internal


_SAME_DEG = 0.01
"""A point within this of the plan (or of 0°) is at it, in the sensitivity sentences' words."""


def _change_words(name: str, planned: bool, at_deg: float | None = None, plan_deg: float | None = None) -> str:
    """What ``_step`` more of a parameter means for the surgery at a point where it is ``at_deg``
    (``planned``: against a plan at ``plan_deg``): for a knee's residual contracture, under- or
    less over-correction by where the point lies against the plan, and more contracture or less
    hyperextension by its sign."""
    par = BY_NAME[name]
    words = PARAMETER_WORDS.get(name, name).split(" (")[0]
    if _residual_contracture(name):
        knee = words.split(" flexion")[0]
        detail = "1° less hyperextension" if at_deg is not None and at_deg < -_SAME_DEG else \
            "1° more residual contracture"
        if not planned:
            return f"each degree less correction of the {knee} (its extension limit 1° more flexed: {detail})"
        if at_deg is not None and plan_deg is not None and at_deg < plan_deg - _SAME_DEG:
            return f"each degree less over-correction of the {knee} ({detail})"
        return f"each degree of under-correction of the {knee} ({detail})"
    if par.angle:
        return f"each degree more of {words}"
    return f"each {_step(name):g} {par.unit} more of {words}"


def sensitivity_lines(r: ReportInput, clinical: Clinical | None = None) -> list[str]:
    """The result's sensitivities (solver/ocp/sensitivity.py) in words, at the plan and at the
    answer, each clinical change said to be better or worse (towards or away from normal, by the
    gait at that point in ``clinical``)."""
    res = stored_as(AnalysisResult, r.result)
    sens = res.get("sensitivity") or {}
    assessed = res.get("assessment")
    # A best treatment starts at the plan unless the plan lies outside its range (then at its centre).
    where = {"nominal": "At the plan" if r.type == "worst_case" or "nominal" in r.outcomes else "At the search's start",
             "worst": "At the worst case", "best": "At the best treatment"}
    out = []
    spans = _spans(r)
    pers = [s["per_unit"] for s in sens.values()]
    for role, s in sens.items():
        per = s["per_unit"]
        at = named(s["p_deg"], r.model.get("parameters"))
        for name in r.model.get("parameters", []):
            side = "left" if "left" in name else "right" if "right" in name else ""
            parts = []
            step = _step(name)
            picture = clinical.pictures.get(role) if clinical is not None else None
            named_here = [key.format(side=side) for key, *_ in _SENSITIVE]
            other = {"left": "right", "right": "left"}.get(side, "")
            for key, words, unit, spec in _SENSITIVE:
                d = per.get(key.format(side=side), {}).get(name)
                sides = ((side, d), (other, per.get(key.format(side=other), {}).get(name))) if other else ((side, d),)
                for sd, dd in sides:
                    # The other side's measure where it moves at least half as much as this side's (an
                    # operation on one knee changes the other knee's swing too, often about as much).
                    if dd is None or (sd != side and ("{side}" not in key or abs(dd) < 0.5 * abs(d or 0.0))):
                        continue
                    k = key.format(side=sd)
                    parts.append(f"{words.format(side=sd)} by {_signed(dd * step, spec)} {unit}".replace(" °", "°")
                                 + _direction(k, dd * step, picture, _negligible(k, pers, spans, clinical)))
            if assessed is not None and assessed["name"] not in ("objective", *named_here):
                d = s.get("phi", {}).get(name)
                if d is not None:
                    unit = {"1": "", "deg": "°"}.get(assessed["unit"], f" {assessed['unit']}")
                    parts.append(f"the assessed {assessed['name'].replace('_', ' ')} by {_signed(d * step, '+.3g')}"
                                 f"{unit}")
            phi = per.get("objective", {}).get(name)
            if phi is not None:
                parts.append(f"the model's cost φ by {_signed(phi * step, '+.3g')}")
            if parts:
                i = r.model.get("parameters", []).index(name)
                plan = res.get("p_nominal_deg")
                words = _change_words(name, r.type == "worst_case", s["p_deg"][i], plan[i] if plan else None)
                out.append(f"{where.get(role, role)} ({at}), {words} changes "
                           + ", ".join(parts) + ".")
    for role in res.get("sensitivity_errors") or {}:
        out.append(f"{where.get(role, role)}, how the outcome changes with the operation's parameters could not be "
                   f"computed; {'the worst case' if r.type == 'worst_case' else 'the best treatment'} itself is "
                   "unaffected.")
    for role, s in sens.items():
        if not s.get("kkt_residual", 0.0) <= KKT_RESIDUAL_DOUBT:  # NaN too
            out.append(f"{where.get(role, role)}, the derivatives rest on a nearly singular linear system (relative "
                       f"residual {s['kkt_residual']:.1e}) and may be inexact.")
    if any(NEGLIGIBLE in line for line in out):
        out.append("A change marked small stays below half the smallest change that counts clinically (the "
                   "clinical table's thresholds) across the whole range searched, every parameter at once, by a "
                   "straight-line estimate from the steepest of these derivatives, and between the gaits this "
                   "report shows; gaits elsewhere in the range may differ more (a sweep shows them).")
    if sens and any(NoteKind.of(st.get("method_note") or "") == NoteKind.not_smooth for st in res.get("starts") or []):
        out.append("The search found a place where the gait's constraints switch (the gradients disagreed with the "
                   "values): near it these derivatives hold on one side only.")
    return out
