"""Patient-model description: the 7-body sagittal walker of Section 7.2 (Tables 7.2–7.5).

Plain dataclasses, no web schemas. Lengths in m, masses in kg, inertias in kg·m², joint
bounds in rad internally (the JSON form carries ``_deg``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

SIDES = ("left", "right")
JOINTS = ("hip_left", "knee_left", "hip_right", "knee_right")
"""Actuated joints in the order of τ_a (Table 7.5) and of q4..q7 (Table 7.4)."""

BOUND_NAMES = tuple(f"{j}_{b}" for j in JOINTS for b in ("lower", "upper"))
"""Names of the eight virtual range-of-motion bounds b_i, b̄_i of (4.17); p is a subset."""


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


@dataclass(frozen=True)
class PatientModel:
    """Everything the OCP (7.32) needs about one patient, with its pre-operative bounds."""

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
    """The intervention parameters p: names from ``BOUND_NAMES``."""
    name: str = "patient"

    def __post_init__(self) -> None:
        validate(self)

    def joint(self, name: str) -> JointActuation:
        return getattr(self, name)

    def segments(self) -> dict[str, Segment]:
        return {n: getattr(self, n) for n in SEGMENT_NAMES}

    def bounds(self) -> tuple[float, ...]:
        """All eight virtual bounds in ``BOUND_NAMES`` order (rad)."""
        return tuple(
            getattr(self.joint(j), b) for j in JOINTS for b in ("lower", "upper")
        )

    def p(self) -> tuple[float, ...]:
        """The pre-operative value of the intervention parameters (rad)."""
        return tuple(self.bound(n) for n in self.parameters)

    def bound(self, name: str) -> float:
        joint, side = name.rsplit("_", 1)
        return getattr(self.joint(joint), side)

    def with_p(self, p: tuple[float, ...] | list[float]) -> PatientModel:
        """A copy whose intervention parameters take the values ``p`` (rad)."""
        check_p(self, p)
        model = self
        for name, value in zip(self.parameters, p, strict=True):
            joint, side = name.rsplit("_", 1)
            model = replace(model, **{joint: replace(model.joint(joint), **{side: float(value)})})
        return model

    def bounds_for(self, p: tuple[float, ...] | list[float]) -> tuple[float, ...]:
        """The eight virtual bounds with the intervention parameters set to ``p``."""
        return self.with_p(p).bounds()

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


SEGMENT_NAMES = ("upper_body", "thigh_left", "shank_left", "thigh_right", "shank_right")


def _finite(value: float, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{where}: must be finite, got {value!r}")
    return float(value)


def validate(model: PatientModel) -> None:
    """Reject what makes no physical sense, naming the field (raises ValueError)."""
    for n in SEGMENT_NAMES:
        s: Segment = getattr(model, n)
        if _finite(s.mass, f"{n}.mass_kg") <= 0:
            raise ValueError(f"{n}.mass_kg: must be positive, got {s.mass}")
        if _finite(s.inertia, f"{n}.inertia_kgm2") <= 0:
            raise ValueError(f"{n}.inertia_kgm2: must be positive, got {s.inertia}")
        if len(s.com) != 2:
            raise ValueError(f"{n}.com_m: must be [x, y], got {s.com!r}")
        for i, c in enumerate(s.com):
            _finite(c, f"{n}.com_m[{i}]")
        if n != "upper_body" and _finite(s.length, f"{n}.length_m") <= 0:
            raise ValueError(f"{n}.length_m: must be positive, got {s.length}")
    _finite(model.hip_offset, "hip_offset_m")
    for j in JOINTS:
        a: JointActuation = getattr(model, j)
        for attr in ("tau_max", "damping", "c_lower", "c_upper"):
            if _finite(getattr(a, attr), f"{j}.{attr}") <= 0:
                raise ValueError(f"{j}.{attr}: must be positive, got {getattr(a, attr)}")
        lo = _finite(a.lower, f"{j}.lower_deg")
        hi = _finite(a.upper, f"{j}.upper_deg")
        if lo >= hi:
            raise ValueError(
                f"{j}.lower_deg: must be below {j}.upper_deg, got "
                f"{math.degrees(lo):g} ≥ {math.degrees(hi):g}"
            )
    g = model.gait
    for attr in ("friction", "x_end", "eps_pass", "angle_bound", "velocity_bound"):
        if _finite(getattr(g, attr), f"gait.{attr}") <= 0:
            raise ValueError(f"gait.{attr}: must be positive, got {getattr(g, attr)}")
    if not g.eps_pass < 1:
        raise ValueError(f"gait.eps_pass: must be below 1, got {g.eps_pass}")
    if _finite(g.duration_weight, "gait.duration_weight") < 0:
        raise ValueError(f"gait.duration_weight: must be non-negative, got {g.duration_weight}")
    if not model.parameters:
        raise ValueError("parameters: name at least one intervention parameter")
    for n in model.parameters:
        if n not in BOUND_NAMES:
            raise ValueError(f"parameters: unknown bound {n!r}; choose from {', '.join(BOUND_NAMES)}")
        if not model.joint(n.rsplit("_", 1)[0]).passive:
            raise ValueError(
                f"parameters: {n!r} belongs to a joint without passive reset forces; "
                "its bound would not enter the dynamics (Section 4.3)"
            )
    if len(set(model.parameters)) != len(model.parameters):
        raise ValueError("parameters: names must be distinct")


def check_p(model: PatientModel, p: tuple[float, ...] | list[float], field_name: str = "p") -> None:
    """p must have one finite value per parameter and keep every bound below its partner."""
    if len(p) != len(model.parameters):
        raise ValueError(
            f"{field_name}: expected {len(model.parameters)} values "
            f"({', '.join(model.parameters)}), got {len(p)}"
        )
    for name, value in zip(model.parameters, p, strict=True):
        v = _finite(value, f"{field_name}.{name}")
        joint, side = name.rsplit("_", 1)
        a = model.joint(joint)
        other = a.upper if side == "lower" else a.lower
        if (side == "lower" and v >= other) or (side == "upper" and v <= other):
            raise ValueError(
                f"{field_name}.{name}: {math.degrees(v):g}° leaves no range of motion "
                f"against {joint}_{'upper' if side == 'lower' else 'lower'} = {math.degrees(other):g}°"
            )
        if abs(v) >= model.gait.angle_bound:
            raise ValueError(
                f"{field_name}.{name}: {math.degrees(v):g}° is outside the joint's physical range "
                f"±{math.degrees(model.gait.angle_bound):g}° (7.29)"
            )


# --- JSON form: SI units in field names, joint bounds in degrees ---------------------------


def to_dict(model: PatientModel) -> dict[str, Any]:
    segs = {
        n: {
            "mass_kg": s.mass,
            "com_m": list(s.com),
            "inertia_kgm2": s.inertia,
            **({"length_m": s.length} if n != "upper_body" else {}),
        }
        for n, s in model.segments().items()
    }
    joints = {
        j: {
            "tau_max_Nm": a.tau_max,
            "damping": a.damping,
            "lower_deg": math.degrees(a.lower),
            "upper_deg": math.degrees(a.upper),
            "c_lower": a.c_lower,
            "c_upper": a.c_upper,
            "passive": a.passive,
        }
        for j in JOINTS
        for a in [model.joint(j)]
    }
    g = asdict(model.gait)
    return {
        "name": model.name,
        "segments": segs,
        "hip_offset_m": model.hip_offset,
        "joints": joints,
        "gait": {
            "friction_coefficient": g["friction"],
            "x_end_m": g["x_end"],
            "eps_pass": g["eps_pass"],
            "angle_bound_rad": g["angle_bound"],
            "velocity_bound": g["velocity_bound"],
            "duration_weight": g["duration_weight"],
        },
        "parameters": list(model.parameters),
    }


def _get(d: dict[str, Any], key: str, where: str) -> Any:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: must be an object")
    if key not in d:
        raise ValueError(f"{where}.{key}: missing" if where else f"{key}: missing")
    return d[key]


def from_dict(data: dict[str, Any]) -> PatientModel:
    """Parse the JSON form (``examples/crouch_patient.json``), raising ValueError naming the field."""
    segs_d = _get(data, "segments", "")
    segs: dict[str, Segment] = {}
    for n in SEGMENT_NAMES:
        s = _get(segs_d, n, "segments")
        com = _get(s, "com_m", f"segments.{n}")
        if not isinstance(com, (list, tuple)) or len(com) != 2:
            raise ValueError(f"{n}.com_m: must be [x, y], got {com!r}")
        segs[n] = Segment(
            mass=_finite(_get(s, "mass_kg", f"segments.{n}"), f"{n}.mass_kg"),
            com=(_finite(com[0], f"{n}.com_m[0]"), _finite(com[1], f"{n}.com_m[1]")),
            inertia=_finite(_get(s, "inertia_kgm2", f"segments.{n}"), f"{n}.inertia_kgm2"),
            length=_finite(s.get("length_m", 0.0), f"{n}.length_m"),
        )
    joints_d = _get(data, "joints", "")
    joints: dict[str, JointActuation] = {}
    for j in JOINTS:
        a = _get(joints_d, j, "joints")
        joints[j] = JointActuation(
            tau_max=_finite(_get(a, "tau_max_Nm", f"joints.{j}"), f"{j}.tau_max"),
            damping=_finite(_get(a, "damping", f"joints.{j}"), f"{j}.damping"),
            lower=math.radians(_finite(_get(a, "lower_deg", f"joints.{j}"), f"{j}.lower_deg")),
            upper=math.radians(_finite(_get(a, "upper_deg", f"joints.{j}"), f"{j}.upper_deg")),
            c_lower=_finite(a.get("c_lower", 30.0), f"{j}.c_lower"),
            c_upper=_finite(a.get("c_upper", 30.0), f"{j}.c_upper"),
            passive=bool(a.get("passive", True)),
        )
    g = data.get("gait", {}) or {}
    default = GaitSettings()
    gait = GaitSettings(
        friction=_finite(g.get("friction_coefficient", default.friction), "gait.friction_coefficient"),
        x_end=_finite(g.get("x_end_m", default.x_end), "gait.x_end_m"),
        eps_pass=_finite(g.get("eps_pass", default.eps_pass), "gait.eps_pass"),
        angle_bound=_finite(g.get("angle_bound_rad", default.angle_bound), "gait.angle_bound_rad"),
        velocity_bound=_finite(g.get("velocity_bound", default.velocity_bound), "gait.velocity_bound"),
        duration_weight=_finite(g.get("duration_weight", default.duration_weight), "gait.duration_weight"),
    )
    params = data.get("parameters", ["knee_left_lower", "knee_right_lower"])
    if not isinstance(params, (list, tuple)) or not all(isinstance(x, str) for x in params):
        raise ValueError("parameters: must be a list of bound names")
    return PatientModel(
        **segs,
        **joints,
        hip_offset=_finite(data.get("hip_offset_m", 0.08091), "hip_offset_m"),
        gait=gait,
        parameters=tuple(params),
        name=str(data.get("name", "patient")),
    )
