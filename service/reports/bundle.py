"""A job as one ZIP: the report, the JSON result, and every solution (JSON, CSV, .mot, .bioMod)."""

from __future__ import annotations

import io
import json
import zipfile

from solver.export.opensim_mot import to_mot
from solver.model.biomod import biomod
from solver.model.patient import PatientModel
from solver.ocp.solution import GaitSolution

from ..exports import solution_csv
from .content import ReportInput


def job_zip(r: ReportInput, report_html: str, solutions: list[tuple[str, int, str]]) -> bytes:
    """``solutions``: (role, id, GaitSolution JSON) of every solution the job stored."""
    buf = io.BytesIO()
    model = PatientModel.from_dict(r.model)
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("report.html", report_html)
        z.writestr("result.json", json.dumps(r.result, indent=1, allow_nan=False))
        z.writestr("request.json", json.dumps({"type": r.type, "patient_id": r.patient_id, "model": r.model,
                                               "intervention": r.intervention}, indent=1))
        for side, phase in (("right", 1), ("left", 2)):
            z.writestr(f"model-phase{phase}.bioMod", biomod(model, side))
        index = []
        for role, sid, data in solutions:
            sol = GaitSolution.from_json(data)
            stem = f"solutions/{sid}-{role}"
            z.writestr(f"{stem}.json", data)
            z.writestr(f"{stem}.csv", solution_csv(sol))
            z.writestr(f"{stem}.mot", to_mot(sol, f"gaitplan-solution-{sid}"))
            index.append({"id": sid, "role": role, "p_deg": sol.p_deg, "objective": sol.objective})
        z.writestr("solutions/index.json", json.dumps(index, indent=1))
    return buf.getvalue()
