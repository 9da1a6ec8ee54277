"""The report page (HTML, server-rendered, every image inline) of one job."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from urllib.parse import urlencode

from jinja2 import Environment, FileSystemLoader, select_autoescape
from markupsafe import Markup

from solver.measured.gait import PELVIS_FORWARD_OF_TRUNK_DEG
from solver.model.parameters import BOUND_NAMES, unit_symbol

from ..job_results import SwitchedResult, stored_as
from .certainty import how_sure, sensitivity_lines
from .clinical import (
    LABELS,
    Clinical,
    clinical,
    clinical_charts,
    clinical_headline,
    clinical_summary,
    held_note,
    measure_rows,
    outside_corridor,
    timing_rows,
)
from .content import (
    PARAMETER_WORDS,
    ReportInput,
    animation,
    assessment_columns,
    deg,
    map_result_role,
    num,
    phi_map_svg,
    snapshots,
    table_rows,
    trajectory_charts,
)
from .context import SCOPE, context, print_css
from .patient_words import (
    anthropometry_words,
    calibrated_values,
    calibration_set_by_plan,
    exam_rows,
    intervention_rows,
    measured_words,
    unfitted,
)
from .svg import CHANGE_COLOURS, LIMB_COLOURS, NORMAL_MEAN, OKABE_ITO, STYLES, colour_words
from .switched import mode_table, switched_charts, switched_verdict
from .verdicts import criterion, extreme_words, verdict

_ENV = Environment(loader=FileSystemLoader(Path(__file__).parent / "templates"),
                   autoescape=select_autoescape(("html", "j2")), trim_blocks=True, lstrip_blocks=True)
_ENV.filters["num"] = num
_ENV.filters["deg"] = deg


def render_report(r: ReportInput, link_token: str | None = None) -> str:
    """The whole page; SVG built by :mod:`.svg` (which escapes its text) goes in as markup. A page
    opened by a signed link (``link_token``) links the ZIP with the same token."""
    done = r.state == "succeeded"
    switched = r.type == "switched_gait"
    model_gait = done and not switched
    charts = {k: [Markup(c) for c in v] for k, v in trajectory_charts(r).items()} if model_gait else {}
    anim, phimap, shots = (animation(r), phi_map_svg(r), snapshots(r)) if model_gait else (None, None, None)
    sw = ({k: [Markup(c) for c in v] for k, v in switched_charts(stored_as(SwitchedResult, r.result)).items()}
          if done and switched else {})
    cl = clinical(r) if model_gait else Clinical()
    generated = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    ctx = context(r)
    measures = measure_rows(cl)
    return _ENV.get_template("report.html.j2").render(
        r=r, zip_query=urlencode({"token": link_token}) if link_token else "",
        verdict=switched_verdict(stored_as(SwitchedResult, r.result), r.state) if done and switched else verdict(r),
        switched=sw, phases=mode_table(stored_as(SwitchedResult, r.result)) if sw else [],
        rows=table_rows(r) if model_gait else [], columns=assessment_columns(r.model),
        charts=charts, animation=Markup(anim) if anim else None, phi_map=Markup(phimap) if phimap else None,
        map_role=map_result_role(r.type), map_cross=colour_words(STYLES[map_result_role(r.type)].colour),
        snapshots=Markup(shots) if shots else None,
        intervention_rows=intervention_rows(r), calibration_set_by_plan=calibration_set_by_plan(r),
        unfitted=unfitted(r) if done else None, calibrated_values=calibrated_values(r),
        bound_names=BOUND_NAMES, exam_rows=exam_rows(r), styles=STYLES,
        limb_colours=LIMB_COLOURS, palette=OKABE_ITO, normal_mean=NORMAL_MEAN, change_colours=CHANGE_COLOURS,
        clinical=cl, labels=LABELS, measures=measures, held_note=held_note(cl, measures), timing=timing_rows(cl, r),
        clinical_charts=[Markup(c) for c in clinical_charts(cl)], outside=outside_corridor(cl),
        clinical_summary=clinical_summary(cl), clinical_headline=clinical_headline(cl, r.type) if done else "",
        criterion=criterion(r.intervention or {}),
        extreme=extreme_words(r.intervention or {}), how_sure=how_sure(r), sensitivities=sensitivity_lines(r, cl),
        scope=SCOPE if not switched else (), pelvis_offset=PELVIS_FORWARD_OF_TRUNK_DEG, context=ctx,
        print_css=print_css(ctx, generated),
        measured_words=measured_words(r), anthropometry=anthropometry_words(r),
        p_units=", ".join(f"{PARAMETER_WORDS.get(n, n).split(' (')[0]} ({unit_symbol(n).strip()})"
                          for n in r.model.get("parameters", [])),
        generated=generated, refresh=r.state in ("queued", "running"),
    )
