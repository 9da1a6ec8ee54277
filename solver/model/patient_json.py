"""The patient's JSON form as a pydantic model, generated from the parameter registry.

The CLI's patient files (``cli_common.load_patient``), the API's request body and its OpenAPI schema all use this one
declaration: every number is a strict, finite float inside its registry range, unknown fields
are rejected, and an error names the field.
"""

from __future__ import annotations

from types import GenericAlias
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, create_model

from .parameters import JOINTS, REGISTRY, SEGMENT_NAMES, Parameter


class _Strict(BaseModel):
    """Unknown fields rejected; every number and flag declared ``Strict`` (no "1" for 1.0, no
    true for 1.0); arrays may be lists."""
    model_config = ConfigDict(extra="forbid")


def _number(par: Parameter) -> Any:
    kind = Annotated[float, Strict(), Field(ge=par.lo, le=par.hi, allow_inf_nan=False,
                                  description=f"{par.words} [{par.unit}] (registry: {par.name})")]
    return (kind, ... if par.default is None else par.default)


def _group(prefix: str) -> dict[str, Parameter]:
    """Registry entries whose JSON field lies directly under ``prefix``, by their last key."""
    out = {}
    for par in REGISTRY:
        head, _, last = par.field.rpartition(".")
        if head == prefix:
            out[last] = par
    return out


def _segment_model(name: str) -> type[BaseModel]:
    fields: dict[str, Any] = {}
    pars = _group(f"segments.{name}")
    com = [pars.pop("com_m[0]"), pars.pop("com_m[1]")]
    for key, par in pars.items():
        fields[key] = _number(par)
    if "length_m" not in fields:  # the trunk has no length; models stored before the registry carry 0.0
        fields["length_m"] = (Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)],
                              Field(default=0.0, description="not used (the upper body has no distal point)"))
    fields["com_m"] = (GenericAlias(tuple, (_number(com[0])[0], _number(com[1])[0])),  # tuple[x, y] of two fields
                       Field(description="centre of mass [x, y] in m from the proximal joint"))
    return create_model(f"Segment_{name}", __base__=_Strict, **fields)


def _joint_model(name: str) -> type[BaseModel]:
    fields: dict[str, Any] = {key: _number(par) for key, par in _group(f"joints.{name}").items()}
    fields["passive"] = (Annotated[bool, Strict()],
                         Field(default=True, description="passive reset forces (4.17) act at its bounds"))
    return create_model(f"Joint_{name}", __base__=_Strict, **fields)


_segments: dict[str, Any] = {n: (_segment_model(n), ...) for n in SEGMENT_NAMES}
_joints: dict[str, Any] = {j: (_joint_model(j), ...) for j in JOINTS}
SegmentsJSON = create_model("Segments", __base__=_Strict, **_segments)
JointsJSON = create_model("Joints", __base__=_Strict, **_joints)
GaitJSON = create_model("Gait", __base__=_Strict, **{k: _number(p) for k, p in _group("gait").items()})

PatientJSON = create_model(
    "PatientModel",
    __base__=_Strict,
    __doc__="The 7-body walker of Section 7.2 (Tables 7.2–7.5): solver/model/parameters.py lists every field.",
    name=(str, Field(default="patient", max_length=100, description="a label for the model, not the patient")),
    segments=(SegmentsJSON, ...),
    hip_offset_m=_number(next(p for p in REGISTRY if p.field == "hip_offset_m")),
    joints=(JointsJSON, ...),
    gait=(GaitJSON, Field(default_factory=GaitJSON)),
    parameters=(list[Annotated[str, Field(max_length=64)]],
                Field(default=["knee_left_lower", "knee_right_lower"], max_length=16,
                      description="registry names of the intervention parameters p")),
)


def field_of(loc: tuple[int | str, ...]) -> str:
    """A pydantic ``loc`` as the registry's dotted field: ('segments', 'x', 'com_m', 1) → segments.x.com_m[1]."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_error(e: ValueError) -> ValueError:
    """A ValueError ``field: message`` from pydantic's ValidationError (the first error)."""
    if not isinstance(e, ValidationError):
        return e
    err = e.errors()[0]
    where = field_of(tuple(err["loc"])) or "model"
    got = err.get("input")
    shown = repr(got)[:200] if not isinstance(got, dict) else "an object"
    return ValueError(f"{where}: {err['msg']}, got {shown}")
