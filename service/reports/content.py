"""What a report says: the verdict sentence, the Table 7.6-like rows, and the data of each plot.

Plain functions of a finished job (its result, its patient model and the solutions it stored by
role); the page layout is :mod:`service.reports.page`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solver.bilevel.assessment import ASSESSMENT_NAMES, assessment_for, knee_constants
from solver.measured.gait import MeasuredGait
from solver.model.intervention import Intervention
from solver.model.kinematics import joint_points, positions_at, resample_cycle
from solver.model.parameters import REGISTRY, unit_symbol
from solver.model.patient import PatientModel
from solver.model.state import Q, qdot
from solver.ocp.solution import GaitSolution
from solver.summaries import AssessmentSummary

from ..job_request import CalibratedTo
from ..job_results import AnalysisResult, SweepJobResult, stored_as
from .svg import (
    PAPER,
    STYLES,
    Marker,
    Series,
    Snapshot,
    VLine,
    Walker,
    line_chart,
    phi_map,
    stick_animation,
    stick_snapshots,
)

OUTCOME_LABELS = {"preop": "today (model of the pre-operative gait)", "nominal": "as planned",
                  "worst": "worst case", "best": "best treatment", "calibrated": "calibrated model"}
OUTCOME_ORDER = ("preop", "calibrated", "nominal", "best", "worst")
PARAMETER_WORDS = {p.name: p.words for p in REGISTRY}
"""What the report calls each patient parameter: the registry's words."""
BELOW_ZERO = {p.name: p.below_zero for p in REGISTRY if p.below_zero}
"""What a negative value of a parameter allows, where a report must say it (a knee's hyperextension)."""


EDGE_TOLERANCE = 1e-3
"""A coordinate within this (in its unit) of a bound of Ω_p lies on the edge."""


def edge_words(iv: Intervention, p: list[float]) -> list[str]:
    """Each coordinate of p on an edge of Ω_p, in words (none for a parameter held fixed)."""
    out = []
    for name, v, (lo, hi) in zip(iv.parameters, p, iv.box, strict=True):
        if hi == lo:  # a parameter held fixed: no edge to lie on
            continue
        for bound, words in ((lo, "lower"), (hi, "upper")):
            if abs(v - bound) < EDGE_TOLERANCE * max(1.0, abs(bound)):
                out.append(f"{PARAMETER_WORDS.get(name, name).split(' (')[0]} at the {deg([bound], [name])} end "
                           f"({words}) of the range searched")
    return out


def overcorrected(iv: Intervention, p: list[float]) -> bool:
    """Whether p corrects a parameter past zero where that is an over-correction (hyperextension)."""
    return any(n in BELOW_ZERO and v < -0.005 for n, v in zip(iv.parameters, p, strict=True))


def intervention_of(r: ReportInput) -> Intervention | None:
    spec = r.intervention
    return Intervention.from_spec(spec, r.model.get("parameters", [])) if spec else None


@dataclass
class ReportInput:
    """A job as the report needs it; ``outcomes`` maps a role (preop, nominal, worst, best) to
    its solution, ``solutions`` lists (id, role, p_deg) of every solution the job stored."""

    job_id: str
    type: str
    state: str
    patient_id: str
    model: dict[str, Any]
    intervention: dict[str, Any] | None
    result: dict[str, Any] | None
    """The stored result as the database holds it (JSON) when the job succeeded, else its progress;
    read through the typed views of service/job_results.py."""
    error: str | None
    finished_at: str | None
    outcomes: dict[str, GaitSolution] = field(default_factory=dict)
    solutions: list[dict[str, Any]] = field(default_factory=list)
    exam: dict[str, Any] | None = None
    """The physical exam the patient's model was built from (frozen with the job)."""
    measured: MeasuredGait | None = None
    """A calibration's measured gait, or the one today's model was calibrated to."""
    calibrated_to: CalibratedTo | None = None
    """When today's model came from a calibration: its job, gait and RMS (routes/patients.py)."""
    measured_left_out: str = ""
    """Why the job's measured gait is not shown (stored before a check it fails), or ''."""
    measured_not_fitted: bool = False
    """The measured gait is the patient's latest, drawn beside a model not calibrated to it."""


def deg(p: Any, names: list[str] | tuple[str, ...] | None = None) -> str:
    """p in its parameters' units (``names``; degrees when not given)."""
    if p is None:
        return "—"
    units = [unit_symbol(n) for n in names] if names else ["°"] * len(p)
    return ", ".join(true_minus(f"{round(v, 2) + 0.0:g}") + u for v, u in zip(p, units, strict=False))


def true_minus(number: str) -> str:
    """A number as a report prints it: a true minus sign, which print does not lose as it may a hyphen."""
    return number.replace("-", "−")


def named(p: Any, names: list[str] | tuple[str, ...] | None) -> str:
    """p with each parameter's words: 'left knee flexion contracture 10°, right knee flexion contracture 10°'."""
    if p is None:
        return "—"
    if not names:
        return deg(p)
    return ", ".join(f"{PARAMETER_WORDS.get(n, n).split(' (')[0]} {deg([v], [n])}"
                     + (f" ({deg([-v], [n])} of {BELOW_ZERO[n]} allowed: an over-correction)"
                        if n in BELOW_ZERO and v < -0.005 else "")
                     for n, v in zip(names, p, strict=True))


def num(v: Any, digits: int = 3) -> str:
    return f"{v:.{digits}g}" if isinstance(v, (int, float)) and math.isfinite(v) else "—"


def box_words(spec: dict[str, Any]) -> str:
    """'±5° around the plan' when Ω_p is symmetric about p_nom, else the intervals, in units."""
    iv = Intervention.from_spec(spec)
    units = [unit_symbol(n) for n in iv.parameters]
    halves = [round((hi - lo) / 2, 6) for lo, hi in iv.box]
    if all(abs((lo + hi) / 2 - n) < 1e-9 for (lo, hi), n in zip(iv.box, iv.p_nominal, strict=True)):
        if len(set(zip(halves, units, strict=True))) == 1:
            return f"±{halves[0]:g}{units[0]} around the plan"
        return "±(" + ", ".join(f"{h:g}{u}" for h, u in zip(halves, units, strict=True)) + ") around the plan"
    return "the range " + " × ".join(f"[{true_minus(f'{lo:g}')}{u}, {true_minus(f'{hi:g}')}{u}]"
                                     for (lo, hi), u in zip(iv.box, units, strict=True))


def table_rows(r: ReportInput) -> list[dict[str, Any]]:
    """One row per outcome like Table 7.6: p, T1, T2 − T1 and every assessment (speed among them)."""
    model = PatientModel.from_dict(r.model)
    rows = []
    for role in OUTCOME_ORDER:
        s = r.outcomes.get(role)
        if s is None:
            continue
        row = {"role": role, "label": OUTCOME_LABELS[role], "p": deg(s.p_deg, s.parameters), "T1": s.T1,
               "T2_minus_T1": s.T2 - s.T1, "T2": s.T2}
        row |= {a: assessment_for(model, a).value(s) for a in ASSESSMENT_NAMES}
        rows.append(row)
    return rows


def assessment_columns(model: dict[str, Any]) -> list[AssessmentSummary]:
    pm = PatientModel.from_dict(model)
    return [assessment_for(pm, a).describe() for a in ASSESSMENT_NAMES]


_Q_PLOTS = (("hip height y_p", Q.YP, "m", 1.0), ("trunk angle φ_p (backward +)", Q.PHI_P, "deg", 180 / math.pi),
            ("left hip φ_h,l", Q.HIP_L, "deg", 180 / math.pi), ("right hip φ_h,r", Q.HIP_R, "deg", 180 / math.pi),
            ("left knee flexion φ_k,l", Q.KNEE_L, "deg", 180 / math.pi),
            ("right knee flexion φ_k,r", Q.KNEE_R, "deg", 180 / math.pi))
_CONTROLS = (("left hip", 0), ("left knee", 1), ("right hip", 2), ("right knee", 3))


def _cycle(s: GaitSolution) -> np.ndarray:
    return np.asarray(s.time_grid()["t"]) / s.T2 * 100.0


def trajectory_charts(r: ReportInput) -> dict[str, list[str]]:
    """Figs. 7.10–7.17 for engineers, at the shooting nodes on the right leg's cycle (0–100 %):
    coordinates, velocities (the impact jumps at T1 and T2 show as vertical steps), controls,
    passive knee torques. The clinical charts are reports/clinical.py's."""
    out: dict[str, list[str]] = {"coordinates": [], "velocities": [], "controls": [], "passive": []}
    roles = [k for k in OUTCOME_ORDER if k in r.outcomes]
    if not roles:
        return out
    grids = {k: r.outcomes[k].time_grid() for k in roles}
    cyc = {k: _cycle(r.outcomes[k]) for k in roles}
    x_lab = "% of the right cycle; left initial contact at T1"
    for title, qi, unit, f in _Q_PLOTS:
        out["coordinates"].append(line_chart(title, [
            Series.styled(STYLES[k].short, cyc[k], grids[k]["x"][:, qi] * f, STYLES[k]) for k in roles],
            x_lab, unit, legend=True))
        vunit = f"{unit}/s"
        out["velocities"].append(line_chart(f"{title}, velocity", [
            Series.styled(STYLES[k].short, cyc[k], grids[k]["x"][:, qdot(qi)] * f, STYLES[k]) for k in roles],
            x_lab, vunit, legend=True))
    for title, j in _CONTROLS:
        out["controls"].append(line_chart(f"{title} control u", [
            Series.styled(STYLES[k].short, cyc[k], grids[k]["u"][:, j], STYLES[k]) for k in roles],
            x_lab, "fraction of τ_max", legend=True))
    model = PatientModel.from_dict(r.model)
    default = ((model.knee_left.tau_max, model.knee_right.tau_max), (model.knee_left.damping, model.knee_right.damping))
    for i, (side, j) in enumerate((("left", 1), ("right", 3))):
        out["passive"].append(line_chart(f"passive {side} knee torque", [
            Series.styled(STYLES[k].short, cyc[k],
                          grids[k]["passive"][:, j] * knee_constants(r.outcomes[k], default)[0][i], STYLES[k])
            for k in roles], x_lab, "N·m", legend=True))
    return out


SNAPSHOT_EVENTS = ("initial contact", "mid-stance", "foot off", "mid-swing")
"""Of the right leg; its foot off is the left's initial contact."""


def _event_times(s: GaitSolution) -> list[float]:
    """Times of ``SNAPSHOT_EVENTS``: the right foot is in stance from 0 to T1 (Section 7.2)."""
    return [0.0, s.T1 / 2, s.T1, (s.T1 + s.T2) / 2]


def animation(r: ReportInput) -> str | None:
    model = PatientModel.from_dict(r.model)
    walkers = []
    for k in OUTCOME_ORDER:
        if k in r.outcomes:
            s = r.outcomes[k]
            # Drawn with the segments the outcome was solved for (an intervention may change a length).
            walkers.append(Walker(STYLES[k].short, s.T2, resample_cycle(s, model.with_p(s.p), 48).points))
    return stick_animation(walkers) if walkers else None


def snapshots(r: ReportInput) -> str | None:
    """Each outcome at the right leg's initial contact, mid-stance, foot off and mid-swing."""
    model = PatientModel.from_dict(r.model)
    shots = [Snapshot(STYLES[k].short, SNAPSHOT_EVENTS,
                      joint_points(model.with_p(s.p), positions_at(s, np.array(_event_times(s)))))
             for k in OUTCOME_ORDER if (s := r.outcomes.get(k)) is not None]
    return stick_snapshots(shots) if shots else None


def map_result_role(job_type: str) -> str:
    """The outcome whose point the map marks with a cross, in that outcome's colour (``STYLES``)."""
    return "best" if job_type == "best_treatment" else "worst"


def _map_markers(r: ReportInput, p_result: Any, result_label: str) -> list[Marker]:
    iv = intervention_of(r)
    ms = []
    if iv is not None:
        ms.append(Marker("p_nom (the plan)", list(iv.p_nominal), "circle", PAPER))
    if p_result is not None:
        ms.append(Marker(result_label, p_result, "cross", STYLES[map_result_role(r.type)].colour))
    return ms


def _today(v: float | None) -> tuple[str, float] | None:
    return ("today", float(v)) if isinstance(v, (int, float)) and math.isfinite(v) else None


def _phi_curve(r: ReportInput, iv: Intervention, points: list[Any], values: list[float],
               result: Any, result_label: str, today: Any) -> str | None:
    """A one-parameter Ω_p's answer to Fig. 7.13: the assessment over the parameter at the points
    solved, today's value as a level line, the plan and the answer as vertical lines."""
    what = (r.intervention or {}).get("assessment", "objective")
    # a failed evaluation's value is stored as null (json_safe)
    xy = sorted((float(p[0]), float(v)) for p, v in zip(points, values, strict=True)
                if isinstance(v, (int, float)) and math.isfinite(v))
    if len(xy) < 3:  # two points drawn as a line would claim the outcome is linear between them
        return None
    name = iv.parameters[0]
    lo, hi = iv.box[0]
    series = [Series("solved", [x for x, _ in xy], [y for _, y in xy], STYLES["worst"].colour, "", 1.6)]
    if isinstance(today, (int, float)) and math.isfinite(today):
        series.append(Series("today", [lo, hi], [float(today)] * 2, STYLES["preop"].colour, "4 3", 1.2))
    lines = [VLine(float(iv.p_nominal[0]), "plan", STYLES["nominal"].colour, "2 2")] if lo <= iv.p_nominal[0] <= hi \
        else []
    if result is not None:
        lines.append(VLine(float(result[0]), result_label, STYLES["worst"].colour, ""))
    return line_chart(f"{what} at each operation solved ({len(xy)})", series,
                      f"{PARAMETER_WORDS.get(name, name).split(' (')[0]} ({unit_symbol(name).strip()})", what,
                      width=420, height=240, vlines=lines, legend=True)


def phi_map_svg(r: ReportInput) -> str | None:
    """Fig. 7.13: φ(g(p)) over Ω_p — the sweep's grid, or the points the BOBYQA search solved; over
    a one-parameter Ω_p, a curve."""
    spec, iv = r.intervention or {}, intervention_of(r)
    if iv is None or r.state != "succeeded":
        return None
    if len(iv.box) == 1:
        if r.type == "sweep":
            sw = stored_as(SweepJobResult, r.result)
            pts, top = sw.get("points", []), sw.get("worst")
            return _phi_curve(r, iv, [q["p"] for q in pts],
                              [q["value"] if q.get("status") == "success" else math.nan for q in pts],
                              top["p"] if top else None, "worst", sw.get("phi_preop"))
        res1 = stored_as(AnalysisResult, r.result)
        ev1 = res1.get("evaluations") or []
        if r.type in ("worst_case", "best_treatment") and ev1:
            is_worst = r.type == "worst_case"
            return _phi_curve(r, iv, [e["p_deg"] for e in ev1], [e.get("value", math.nan) for e in ev1],
                              res1.get("p_worst_deg") if is_worst else res1.get("p_best_deg"),
                              "worst" if is_worst else "best", res1.get("phi_preop"))
        return None
    if len(iv.box) != 2:
        return None
    box = [list(b) for b in iv.box]
    words = [f"{PARAMETER_WORDS.get(n, n)} ({unit_symbol(n).strip()})" for n in iv.parameters]
    axes = (words[0], words[1])
    what = spec.get("assessment", "objective")
    if r.type == "sweep":
        sw = stored_as(SweepJobResult, r.result)
        pts = sw.get("points", [])
        worst = sw.get("worst")
        return phi_map(f"{what} over the uncertainty set (grid of {len(pts)} solved operations)", axes, box,
                       [q["p"] for q in pts], [q["value"] if q.get("status") == "success" else math.nan for q in pts],
                       _map_markers(r, worst["p"] if worst else None, "worst point"), True, what,
                       reference=_today(sw.get("phi_preop")))
    res = stored_as(AnalysisResult, r.result)
    evals = res.get("evaluations") or []
    if r.type in ("worst_case", "best_treatment") and evals:
        return phi_map(f"{what} at each operation the search solved ({len(evals)} evaluations)", axes, box,
                       [e["p_deg"] for e in evals], [e.get("value", math.nan) for e in evals],
                       _map_markers(r, res.get("p_worst_deg") if r.type == "worst_case" else res.get("p_best_deg"),
                                    "worst point" if r.type == "worst_case" else "best point"),
                       False, what, reference=_today(res.get("phi_preop")))
    return None
