"""Patient-model description: the 7-body sagittal walker of Section 7.2 (Tables 7.2–7.5).

Plain dataclasses; every number in them is an entry of the registry (``parameters.py``), which
also gives the JSON form (``patient_json.py``) and the NLP parameter vector θ. Lengths in m,
masses in kg, inertias in kg·m², joint bounds in rad internally (the JSON form carries ``_deg``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .parameters import (
    BOUND_NAMES,
    BY_NAME,
    CALIBRATABLE,
    INTERVENABLE,
    JOINTS,
    REGISTRY,
    SEGMENT_NAMES,
    SIDES,
    THETA,
    Parameter,
    parameter,
)

OCP_PARAMETERS = tuple(dict.fromkeys((*INTERVENABLE, *CALIBRATABLE)))
"""What the OCP's p may name: an intervention's parameters, or a calibration's."""

__all__ = ["BOUND_NAMES", "JOINTS", "SEGMENT_NAMES", "SIDES", "GaitSettings", "JointActuation",
           "PatientModel", "Segment", "check_p", "validate"]


@dataclass(frozen=True)
class Segment:
    """A rigid segment in the sagittal plane (Table 7.3)."""

    mass: float
    com: tuple[float, float]
    """Centre of mass relative to the segment origin (its proximal joint), non-rotated."""
    inertia: float
    """Moment of inertia about the centre of mass for rotations in the (x, y)-plane."""
    length: float = 0.0
    """Distance origin → distal point: thigh → knee (Table 7.2), shank → foot contact point."""


@dataclass(frozen=True)
class JointActuation:
    """Torque generation of one actuated joint, (4.18)/(7.16).

    τ = τ_max [u + e^{-c(φ-b)} - e^{c̄(φ-b̄)} - β φ̇]; the two exponentials are the passive
    reset forces (4.17) and only act when ``passive`` is set.
    """

    tau_max: float
    damping: float
    lower: float
    upper: float
    c_lower: float = 30.0
    c_upper: float = 30.0
    passive: bool = True


@dataclass(frozen=True)
class GaitSettings:
    """Constants of the OCP (7.32) listed after (7.31)."""

    friction: float = 0.65
    x_end: float = 0.9
    eps_pass: float = 0.1
    angle_bound: float = 3.0
    velocity_bound: float = 10.0
    duration_weight: float = 0.1


def _get(obj: Any, path: tuple[str | int, ...]) -> float:
    for step in path:
        obj = obj[step] if isinstance(step, int) else getattr(obj, step)
    return float(obj)


def _set(obj: Any, path: tuple[str | int, ...], value: float) -> Any:
    head, rest = path[0], path[1:]
    if isinstance(head, int):
        items = list(obj)
        items[head] = value if not rest else _set(items[head], rest, value)
        return tuple(items)
    return replace(obj, **{head: value if not rest else _set(getattr(obj, head), rest, value)})


@dataclass(frozen=True)
class PatientModel:
    """Everything the OCP (7.32) needs about one patient, with its pre-operative values."""

    upper_body: Segment
    thigh_left: Segment
    shank_left: Segment
    thigh_right: Segment
    shank_right: Segment
    hip_left: JointActuation
    knee_left: JointActuation
    hip_right: JointActuation
    knee_right: JointActuation
    hip_offset: float = 0.08091
    """Out-of-plane offset of the hip joints (Table 7.2, z); no effect on planar dynamics."""
    gait: GaitSettings = field(default_factory=GaitSettings)
    parameters: tuple[str, ...] = ("knee_left_lower", "knee_right_lower")
    """The OCP parameters p: registry names (``OCP_PARAMETERS``: an intervention's or a calibration's)."""
    name: str = "patient"

    def __post_init__(self) -> None:
        validate(self)

    def joint(self, name: str) -> JointActuation:
        return getattr(self, name)

    def segments(self) -> dict[str, Segment]:
        return {n: getattr(self, n) for n in SEGMENT_NAMES}

    def value(self, name: str) -> float:
        """The registry parameter ``name`` in the solver's units (SI, rad)."""
        return _get(self, BY_NAME[name].path)

    def with_values(self, values: dict[str, float]) -> PatientModel:
        """A copy with registry parameters set (solver units), validated."""
        model: Any = self
        for name, v in values.items():
            model = _set(model, BY_NAME[name].path, float(v))
        return replace(model)

    def topology(self) -> dict[str, object]:
        """What the NLP graph depends on beyond θ: which joints have passive reset forces."""
        return {"passive": [self.joint(j).passive for j in JOINTS]}

    def theta(self) -> np.ndarray:
        """θ: the values of every NLP parameter, in ``parameters.THETA`` order."""
        return np.array([self.value(p.name) for p in THETA])

    def bounds(self) -> tuple[float, ...]:
        """All eight virtual bounds in ``BOUND_NAMES`` order (rad)."""
        return tuple(self.value(n) for n in BOUND_NAMES)

    def p(self) -> tuple[float, ...]:
        """The pre-operative value of the intervention parameters (solver units)."""
        return tuple(self.value(n) for n in self.parameters)

    def with_p(self, p: tuple[float, ...] | list[float]) -> PatientModel:
        """A copy whose intervention parameters take the values ``p`` (solver units)."""
        check_p(self, p)
        return self.with_values(dict(zip(self.parameters, p, strict=True)))

    def theta_for(self, p: tuple[float, ...] | list[float]) -> np.ndarray:
        """θ with the intervention parameters set to ``p``."""
        return self.with_p(p).theta()

    def with_parameters(self, names: tuple[str, ...] | list[str]) -> PatientModel:
        """The same patient with other intervention parameters (validated)."""
        return replace(self, parameters=tuple(names))

    def scaled(self, mass: float = 1.0, length: float = 1.0) -> PatientModel:
        """A variation: masses × ``mass``, lengths and centres of mass × ``length``.

        Inertias scale with m·l² as for a segment of the same shape.
        """
        kw: dict[str, Any] = {}
        for n, s in self.segments().items():
            kw[n] = Segment(
                mass=s.mass * mass,
                com=(s.com[0] * length, s.com[1] * length),
                inertia=s.inertia * mass * length**2,
                length=s.length * length,
            )
        return replace(self, hip_offset=self.hip_offset * length, **kw)

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PatientModel:
        return from_dict(data)

    @classmethod
    def load(cls, path: str | Path) -> PatientModel:
        return from_dict(json.loads(Path(path).read_text()))


def _finite(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{where}: must be finite, got {value!r}")
    return float(value)


def _in_range(par: Parameter, internal: float, where: str) -> None:
    v = par.to_unit(_finite(internal, where))
    if not par.lo <= v <= par.hi:
        raise ValueError(f"{where}: must be between {par.lo:g} and {par.hi:g} {par.unit}, got {v:g}")


def validate(model: PatientModel) -> None:
    """Reject what makes no physical sense, naming the field (raises ValueError)."""
    for par in REGISTRY:
        _in_range(par, _get(model, par.path), par.field)
    for j in JOINTS:
        a = model.joint(j)
        if a.lower >= a.upper:
            raise ValueError(
                f"joints.{j}.lower_deg: must be below joints.{j}.upper_deg, got "
                f"{math.degrees(a.lower):g} ≥ {math.degrees(a.upper):g}"
            )
    if not model.parameters:
        raise ValueError("parameters: name at least one intervention parameter")
    for n in model.parameters:
        parameter(n, allowed=OCP_PARAMETERS)
        owner = BY_NAME[n].path[0]
        if n.endswith(("_lower", "_upper")) and owner in JOINTS and not model.joint(str(owner)).passive:
            raise ValueError(
                f"parameters: {n!r} belongs to a joint without passive reset forces; "
                "it would not enter the dynamics (Section 4.3)"
            )
    if len(set(model.parameters)) != len(model.parameters):
        raise ValueError("parameters: names must be distinct")


def check_p(model: PatientModel, p: tuple[float, ...] | list[float], field_name: str = "p") -> None:
    """p must have one finite value per parameter inside its registry range, and keep every
    virtual bound below its partner and inside the joint's physical range (7.29)."""
    if len(p) != len(model.parameters):
        raise ValueError(
            f"{field_name}: expected {len(model.parameters)} values "
            f"({', '.join(model.parameters)}), got {len(p)}"
        )
    values = dict(zip(model.parameters, p, strict=True))
    for name, value in values.items():
        par = BY_NAME[name]
        v = _finite(value, f"{field_name}.{name}")
        _in_range(par, v, f"{field_name}.{name}")
        if name not in BOUND_NAMES:
            continue
        joint, side = name.rsplit("_", 1)
        partner = f"{joint}_{'upper' if side == 'lower' else 'lower'}"
        other = values.get(partner, model.value(partner))
        if (side == "lower" and v >= other) or (side == "upper" and v <= other):
            raise ValueError(
                f"{field_name}.{name}: {math.degrees(v):g}° leaves no range of motion "
                f"against {partner} = {math.degrees(other):g}°"
            )
        if abs(v) >= model.gait.angle_bound:
            raise ValueError(
                f"{field_name}.{name}: {math.degrees(v):g}° is outside the joint's physical range "
                f"±{math.degrees(model.gait.angle_bound):g}° (7.29)"
            )


# --- JSON form: the registry's fields, joint bounds in degrees -----------------------------


def _put(out: dict[str, Any], dotted: str, value: object) -> None:
    """Set ``out[a][b]…`` at a registry field such as ``segments.thigh_left.com_m[1]``."""
    keys = dotted.split(".")
    node = out
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    last = keys[-1]
    if "[" in last:
        name, i = last.rstrip("]").split("[")
        node.setdefault(name, [0.0, 0.0])[int(i)] = value
    else:
        node[last] = value


def to_dict(model: PatientModel) -> dict[str, Any]:
    """The JSON form (``examples/crouch_patient.json``)."""
    out: dict[str, Any] = {"name": model.name}
    for par in REGISTRY:
        _put(out, par.field, par.to_unit(_get(model, par.path)))
    for j in JOINTS:
        _put(out, f"joints.{j}.passive", model.joint(j).passive)
    out["parameters"] = list(model.parameters)
    return out


def from_dict(data: dict[str, Any]) -> PatientModel:
    """Parse the JSON form, raising ValueError naming the field."""
    from .patient_json import PatientJSON, parse_error

    try:
        d = PatientJSON.model_validate(data).model_dump()
    except ValueError as e:
        raise parse_error(e) from None
    segs = {
        n: Segment(mass=s["mass_kg"], com=(s["com_m"][0], s["com_m"][1]), inertia=s["inertia_kgm2"],
                   length=s.get("length_m", 0.0))
        for n, s in d["segments"].items()
    }
    joints = {
        j: JointActuation(tau_max=a["tau_max_Nm"], damping=a["damping"], lower=math.radians(a["lower_deg"]),
                          upper=math.radians(a["upper_deg"]), c_lower=a["c_lower"], c_upper=a["c_upper"],
                          passive=a["passive"])
        for j, a in d["joints"].items()
    }
    g = d["gait"]
    gait = GaitSettings(friction=g["friction_coefficient"], x_end=g["x_end_m"], eps_pass=g["eps_pass"],
                        angle_bound=g["angle_bound_rad"], velocity_bound=g["velocity_bound"],
                        duration_weight=g["duration_weight"])
    parts: dict[str, Any] = {**segs, **joints}  # by field name: PatientJSON admits exactly these keys
    return PatientModel(**parts, hip_offset=d["hip_offset_m"], gait=gait,
                        parameters=tuple(d["parameters"]), name=d["name"])
