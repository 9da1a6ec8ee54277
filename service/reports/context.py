"""Who and what a report is about, in one line for the top of every printed page: the patient
from the exam, the planned procedure and its accuracy, the date; and the model's scope."""

from __future__ import annotations

from dataclasses import dataclass

from markupsafe import Markup

from solver.model.patient import PatientModel

from ..job_types import JOB_TYPES, JobType
from .content import ReportInput, box_words
from .patient_words import intervention_rows


@dataclass(frozen=True)
class Context:
    patient: str
    procedure: str
    when: str


def _patient(r: ReportInput) -> str:
    e = r.exam or {}
    if not e:
        m = PatientModel.from_dict(r.model)
        mass = sum(seg.mass for seg in m.segments().values())
        return f"Patient {r.patient_id} · model “{m.name}” (no exam) · {mass:.0f} kg"
    parts = [f"{e['age_years']:g} years" if e.get("age_years") is not None else None, e.get("sex"),
             f"{e['body_mass_kg']:g} kg" if e.get("body_mass_kg") is not None else None,
             f"{e['height_m']:.2f} m" if e.get("height_m") is not None else None,
             f"GMFCS {e['gmfcs']}" if e.get("gmfcs") else None,
             str(e["topography"]).replace("_", " ") if e.get("topography") else None]
    return f"Patient {r.patient_id} · " + ", ".join(p for p in parts if p)


def context(r: ReportInput) -> Context:
    rows = intervention_rows(r)
    procedure = ("; ".join(f"{row['words']}: {row['today']} today → {row['plan']} planned" for row in rows)
                 + "; " + JOB_TYPES[JobType(r.type)].range_words.format(box=box_words(r.intervention))) \
        if rows and r.intervention \
        else "no operation planned"
    when = f"finished {r.finished_at}" if r.finished_at else r.state
    return Context(_patient(r), procedure, when)


def _css_string(text: str) -> str:
    """A CSS string literal: quotes and backslashes escaped, and nothing that could end the style."""
    out = text.replace("\\", "\\\\").replace('"', '\\"').replace("<", "\\3c ").replace("\n", " ")
    return f'"{out}"'


def print_css(c: Context, generated: str) -> Markup:
    """@page margin boxes: the context at the top of every printed page, date and page number below."""
    return Markup(
        "@page { @top-left { content: " + _css_string(f"{c.patient} · {c.procedure}") + "; font-size: 8pt; }\n"
        "@bottom-left { content: " + _css_string(f"gaitplan report · {c.when} · generated {generated} · "
                                                 "a planning aid from a model, not a measurement")
        + "; font-size: 7.5pt; }\n"
        '@bottom-right { content: "page " counter(page) " of " counter(pages); font-size: 8pt; } }')


SCOPE = (
    "A planar model of seven rigid segments — trunk and pelvis as one body, two thighs, two shanks: no ankle or "
    "foot, no muscles; joint torques stand for the muscles (thesis Chapter 7).",
    "The stride length is prescribed (from the exam, or from leg length): the model's speed changes only through "
    "its cadence.",
    "The operation changes only the parameters under “The planned operation”; nothing else about the child "
    "changes.",
    "No double support: the trailing foot leaves the ground when the leading foot lands.",
    "The predicted gait is the one of least cost φ the model finds; a child may walk otherwise. \"Today\" is the "
    "model's gait before the operation, not a measurement; a measured gait, where one is drawn, is there to compare.",
    "Both legs are equally strong and neither is spastic: a hemiplegic side's weakness or spasticity is not "
    "modelled, and predictions for it may be too good.",
    "The model minimises effort and has no muscles to swing the leg: its knees flex less in swing than a "
    "child's, and an operation often makes both swing knees stiffer in the model. A fall of peak knee flexion "
    "in swing, on either side, is a tendency of the model to weigh before it is read as a prediction.",
    "The model's gait need not be symmetric even where its two legs are (the thesis's own patient walks so): a "
    "difference between the sides of a few degrees, or a change of the side not operated on, is the model's, and "
    "counts only beyond the measure's threshold.",
)
