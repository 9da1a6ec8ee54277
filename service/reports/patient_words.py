"""The patient and the planned operation in words: the exam, the measured gait, today's values of
what the operation changes, and how today's model stands to the child's measurements (the
calibration's fitted values beside the exam's, a measured gait the model was not fitted to)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from solver.calibration.misfit import Misfit, poor_fit_because
from solver.model.anthropometry import THESIS_LEG_M, THESIS_STRIDE_M, patient_from_exam
from solver.model.exam import Exam
from solver.model.parameters import to_units
from solver.model.patient import PatientModel

from ..job_types import JOB_TYPES, JobType
from .content import PARAMETER_WORDS, ReportInput, deg, intervention_of, true_minus

EXAM_WORDS = {"age_years": ("age", "years"), "sex": ("sex", ""), "body_mass_kg": ("body mass", "kg"),
              "height_m": ("height", "m"), "thigh_length_m": ("measured thigh length", "m"),
              "shank_length_m": ("measured shank length", "m"),
              "knee_flexion_contracture_deg": ("knee flexion contracture", "°"),
              "popliteal_angle_deg": ("popliteal angle (recorded, not modelled)", "°"),
              "stride_length_m": ("measured stride length", "m"), "gmfcs": ("GMFCS level", ""),
              "topography": ("topography", ""), "notes": ("notes", "")}


def exam_rows(r: ReportInput) -> list[dict[str, str]]:
    """The physical exam in words, in the order of ``EXAM_WORDS`` (fields not given left out)."""
    out = []
    for key, (words, unit) in EXAM_WORDS.items():
        v = (r.exam or {}).get(key)
        if v is None:
            continue
        if isinstance(v, dict):
            text = ", ".join(f"{sd} {true_minus(f'{v[sd]:g}')}{unit}" + (f" ({-v[sd]:g}° of hyperextension)"
                                                       if key == "knee_flexion_contracture_deg" and v[sd] < 0 else "")
                             for sd in ("left", "right"))
        elif isinstance(v, (int, float)):
            text = true_minus(f"{v:g} {unit}".strip() if unit != "°" else f"{v:g}°")
        else:
            text = str(v).replace("_", " ")
        out.append({"words": words, "value": text})
    return out


def measured_words(r: ReportInput) -> str:
    """Where the measured gait came from and how many cycles of each side it holds."""
    if r.measured is None:
        return (f"the measured gait is left out of this report: it was stored before a check it fails "
                f"({r.measured_left_out.removeprefix('file: ')})") if r.measured_left_out else ""
    g = r.measured
    c = g.cycles()
    return (f"{g.source}; {c.cycles['left']} left and {c.cycles['right']} right cycles averaged"
            + (f" ({c.skipped} with gaps left out)" if c.skipped else "")
            + (f" ({c.unordered} left out whose events do not alternate: an event missing or mislabelled)"
               if c.unordered else ""))


@dataclass(frozen=True)
class Unfitted:
    """How far today's model gait lies from a measured gait it was not calibrated to."""

    largest_rms_deg: float
    because: list[str]
    """Each limit of a good calibration it exceeds (calibration/misfit.py), in words."""


def unfitted(r: ReportInput) -> Unfitted | None:
    """Today's model gait against the patient's measured gait, where the model was not fitted to it."""
    today = r.outcomes.get("preop")
    if not r.measured_not_fitted or r.measured is None or today is None:
        return None
    misfit = Misfit.of(r.measured)
    rms = misfit.rms_deg(today)
    return Unfitted(max(rms.values()), poor_fit_because(rms, misfit.max_difference_deg(today),
                                                        misfit.step_times(today)))


def anthropometry_words(r: ReportInput) -> str:
    """What the exam-built model took from tables rather than from this child."""
    e = r.exam or {}
    if not e:
        return ""
    measured = [w for k, w in (("thigh_length_m", "thigh"), ("shank_length_m", "shank")) if e.get(k) is not None]
    lengths = ("measured " + " and ".join(measured) + " lengths" if measured else
               "no measured segment lengths, so Drillis & Contini's adult proportions of height, which overestimate "
               "a young child's legs")
    girls = "; Jensen measured boys" if e.get("sex") == "female" else ""
    stride = ("its stride, the exam's measured one" if e.get("stride_length_m") is not None else
              "its stride assumed, not measured: the thesis adult's stride per leg length "
              f"({THESIS_STRIDE_M / THESIS_LEG_M:.2f}), on which the model's walking speed and the speed group "
              "of the normal corridors depend")
    return (f"The model's segments: masses by age from Jensen (1986, 1989){girls}; Dempster's adult centres of mass "
            f"(Winter 2009); {lengths}. Its strength: the thesis adult's maximal joint torque scaled by body mass × "
            "leg length, the same at both hips and both knees (a weaker or spastic side is not modelled); "
            f"{stride}.")


def intervention_rows(r: ReportInput) -> list[dict[str, str]]:
    """Each parameter the operation changes, in words: today's value, the plan and its range as the
    analysis reads it (``JobTypeSpec.range_words``)."""
    iv = intervention_of(r)
    if iv is None:
        return []
    names = list(iv.parameters)
    words = JOB_TYPES[JobType(r.type)].range_words
    model = PatientModel.from_dict(r.model)
    today = to_units(names, [model.value(n) for n in names])
    by_exam = _exam_values(r, names)
    return [{"words": PARAMETER_WORDS.get(n, n), "today": deg([t], [n]) + _calibrated_words(t, by_exam.get(n), n),
             "plan": deg([v], [n]), "lo": deg([lo], [n]), "hi": deg([hi], [n]),
             "range": words.format(box=f"[{deg([lo], [n])}, {deg([hi], [n])}]")}
            for n, t, v, (lo, hi) in zip(names, today, iv.p_nominal, iv.box, strict=True)]


def calibration_set_by_plan(r: ReportInput) -> str:
    """The calibrated parameters the operation sets to planned values, in words ('' for none): a
    prediction then does not depend on what they were fitted to."""
    iv = intervention_of(r)
    if r.calibrated_to is None or iv is None:
        return ""
    both = [n for n in r.calibrated_to.fitted if n in iv.parameters]
    return " and ".join(PARAMETER_WORDS.get(n, n) for n in both) if both == r.calibrated_to.fitted else ""


def calibrated_values(r: ReportInput) -> str:
    """'left knee flexion contracture −10° (exam: 0°), right … 25.09° (exam: 20°)': every value the
    calibration fitted, beside the exam's, for the exam section ('' without a calibration)."""
    if r.calibrated_to is None or not r.calibrated_to.fitted:
        return ""
    names = list(r.calibrated_to.fitted)
    model = PatientModel.from_dict(r.model)
    now = to_units(names, [model.value(n) for n in names])
    exam = _exam_values(r, names)
    return ", ".join(f"{PARAMETER_WORDS.get(n, n).split(' (')[0]} {deg([v], [n])}"
                     + (f" (exam: {deg([exam[n]], [n])})" if n in exam else "")
                     for n, v in zip(names, now, strict=True))


def _exam_values(r: ReportInput, names: list[str]) -> dict[str, float]:
    """The parameters' values in the model built from the exam alone (its units), where today's model
    came from a calibration: what the exam says, beside what the fit made of it."""
    if r.calibrated_to is None or not r.exam:
        return {}
    try:
        built = patient_from_exam(Exam.parse(r.exam))
    except ValueError:
        return {}
    # only what the calibration fitted (all, for a calibration stored before it said what it fitted)
    fitted = [n for n in names if n in r.calibrated_to.fitted or not r.calibrated_to.fitted]
    return dict(zip(fitted, to_units(fitted, [built.value(n) for n in fitted]), strict=True))


def _calibrated_words(today: float, by_exam: float | None, name: str) -> str:
    if by_exam is None or math.isclose(today, by_exam, abs_tol=0.05):
        return ""
    return f" in the calibrated model (the exam's: {deg([by_exam], [name])}; the fit's value, not a measurement)"
