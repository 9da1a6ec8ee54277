"""Solver ValueErrors (which name the field) as HTTP 422 validation errors."""

from __future__ import annotations

import re
from typing import Any, NoReturn

from fastapi.exceptions import RequestValidationError

from solver.model.patient import PatientModel

_FIELD = re.compile(r"^([A-Za-z_][\w.\[\]]*): ")


def unprocessable_at(loc: tuple[str, ...], msg: str, given: object = None) -> NoReturn:
    """A 422 about a header or query parameter: ``loc`` as FastAPI gives it (``("query", "since")``)."""
    raise RequestValidationError([{"type": "value_error", "loc": loc, "msg": msg, "input": given}])


def unprocessable(where: tuple[str, ...], err: ValueError | str) -> NoReturn:
    """Raise a 422 whose ``loc`` ends in the field the solver named."""
    msg = str(err)
    m = _FIELD.match(msg)
    loc: list[Any] = ["body", *where]
    if m:
        parts = m.group(1).replace("[", ".").replace("]", "").split(".")
        if where and parts[0] == where[-1]:
            parts = parts[1:]
        loc += [int(p) if p.isdigit() else p for p in parts]
    raise RequestValidationError([{"type": "value_error", "loc": tuple(loc), "msg": msg, "input": None}])


def patient_model(data: dict[str, Any]) -> PatientModel:
    try:
        return PatientModel.from_dict(data)
    except ValueError as e:
        unprocessable(("model",), e)
