"""The patient-parameter registry: every constant of the gait OCP (7.32), declared once.

Each entry names one number of the 7-body walker (Tables 7.2–7.5, the constants after (7.31)):
where it sits in :class:`~solver.model.patient.PatientModel`, its JSON field, its unit, the range
a patient may take, the words a report uses, and whether it enters the NLP graph as a parameter
(θ) or only the simple bounds. The patient's JSON schema (``patient_json``), its validation, the
NLP's parameter vector θ and the intervention parameters all derive from this table.

Values inside the solver are SI with angles in rad; ``unit`` is the unit of the JSON form and of
an intervention's ``p_nominal``/``box`` (degrees for angles).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

SEGMENT_NAMES = ("upper_body", "thigh_left", "shank_left", "thigh_right", "shank_right")
JOINTS = ("hip_left", "knee_left", "hip_right", "knee_right")
"""Actuated joints in the order of τ_a (Table 7.5) and of q4..q7 (Table 7.4)."""
SIDES = ("left", "right")

_SEGMENT_WORDS = {
    "upper_body": "upper body (head, arms, trunk, pelvis)",
    "thigh_left": "left thigh", "shank_left": "left shank",
    "thigh_right": "right thigh", "shank_right": "right shank",
}
_JOINT_WORDS = {"hip_left": "left hip", "knee_left": "left knee", "hip_right": "right hip", "knee_right": "right knee"}


@dataclass(frozen=True)
class Parameter:
    """One patient constant."""

    name: str
    """Registry name, e.g. ``thigh_left_mass``, ``knee_left_lower`` (an intervention names these)."""
    path: tuple[str | int, ...]
    """Attribute path in PatientModel, e.g. ("thigh_left", "com", 1)."""
    field: str
    """Dotted JSON field, e.g. ``segments.thigh_left.mass_kg``; errors name it."""
    unit: str
    """Unit of the JSON form and of interventions."""
    lo: float
    hi: float
    """Valid range in ``unit`` (inclusive)."""
    words: str
    """What a report calls it."""
    in_graph: bool = True
    """An NLP parameter (θ); False: it only enters simple bounds or the exported model."""
    homotopy_step: float = 0.0
    """Largest step, in ``unit``, a homotopy in this parameter takes without an intermediate solve."""
    default: float | None = None
    """The value in ``unit`` when the JSON form leaves the field out (None: required)."""
    fit: tuple[float, float] | None = None
    """The range, in ``unit``, a calibration to a measured gait searches (None: not fitted)."""
    below_zero: str = ""
    """What a value below 0 allows, in words ('hyperextension' for a knee's extension limit); '':
    nothing a report must spell out."""

    @property
    def angle(self) -> bool:
        return self.unit == "deg"

    def to_internal(self, value: float) -> float:
        """From ``unit`` to the solver's SI/rad."""
        return math.radians(value) if self.angle else float(value)

    def to_unit(self, value: float) -> float:
        """From the solver's SI/rad to ``unit``."""
        return math.degrees(value) if self.angle else float(value)

    @property
    def step_internal(self) -> float:
        return self.to_internal(self.homotopy_step)


def _segment_params() -> list[Parameter]:
    out = []
    for s in SEGMENT_NAMES:
        w = _SEGMENT_WORDS[s]
        trunk = s == "upper_body"
        # Ranges hold children of 10 kg to adults of 150 kg (de Leva's fractions of body mass
        # and height, Section 7.2's patient, with room either side).
        out += [
            Parameter(f"{s}_mass", (s, "mass"), f"segments.{s}.mass_kg", "kg",
                      1.0 if trunk else 0.1, 120.0 if trunk else 30.0, f"mass of the {w}",
                      homotopy_step=5.0 if trunk else 1.0),
            Parameter(f"{s}_com_x", (s, "com", 0), f"segments.{s}.com_m[0]", "m", -0.3, 0.3,
                      f"forward offset of the {w}'s centre of mass", homotopy_step=0.02),
            Parameter(f"{s}_com_y", (s, "com", 1), f"segments.{s}.com_m[1]", "m",
                      0.0 if trunk else -0.6, 0.8 if trunk else 0.0,
                      f"{'height' if trunk else 'distance below the joint'} of the {w}'s centre of mass",
                      homotopy_step=0.02),
            Parameter(f"{s}_inertia", (s, "inertia"), f"segments.{s}.inertia_kgm2", "kg·m²", 1e-4, 10.0,
                      f"moment of inertia of the {w} about its centre of mass",
                      # The trunk's inertia grows as m·h², from 0.2 to 2.6 kg·m² over children of
                      # 15–60 kg (de Leva): a limb's 0.02 step would make it every homotopy's longest.
                      homotopy_step=0.1 if trunk else 0.02),
        ]
        if not trunk:
            out.append(Parameter(f"{s}_length", (s, "length"), f"segments.{s}.length_m", "m", 0.1, 0.7,
                                 f"length of the {w}" + (" (knee to the foot point)" if "shank" in s else ""),
                                 homotopy_step=0.02))
    return out


def _joint_params() -> list[Parameter]:
    out = []
    for j in JOINTS:
        w = _JOINT_WORDS[j]
        out += [
            Parameter(f"{j}_tau_max", (j, "tau_max"), f"joints.{j}.tau_max_Nm", "N·m", 1.0, 1000.0,
                      f"{w} strength (maximal active torque, (7.16); the passive torques come on top)",
                      homotopy_step=10.0),
            Parameter(f"{j}_damping", (j, "damping"), f"joints.{j}.damping", "s/rad", 0.0, 1.0,
                      f"{w} damping", homotopy_step=0.02),
            Parameter(f"{j}_c_lower", (j, "c_lower"), f"joints.{j}.c_lower", "1/rad", 1.0, 200.0,
                      f"{w} passive stiffness past its extension limit (the rate, per radian, at which its passive "
                      "torque grows there, (7.16): higher is stiffer)", homotopy_step=5.0, default=30.0),
            Parameter(f"{j}_c_upper", (j, "c_upper"), f"joints.{j}.c_upper", "1/rad", 1.0, 200.0,
                      f"{w} passive stiffness past its flexion limit (the rate, per radian, at which its passive "
                      "torque grows there, (7.16): higher is stiffer)", homotopy_step=5.0, default=30.0),
            Parameter(f"{j}_lower", (j, "lower"), f"joints.{j}.lower_deg", "deg", -180.0, 180.0,
                      f"{w} " + ("flexion contracture (passive extension limit)" if "knee" in j
                                 else "passive extension limit"), homotopy_step=4.0,
                      fit=(-10.0, 60.0) if "knee" in j else (-60.0, 20.0),
                      below_zero="hyperextension" if "knee" in j else ""),
            Parameter(f"{j}_upper", (j, "upper"), f"joints.{j}.upper_deg", "deg", -180.0, 180.0,
                      f"{w} passive flexion limit", homotopy_step=4.0,
                      fit=(60.0, 150.0) if "knee" in j else (20.0, 120.0)),
        ]
    return out


def _gait_params() -> list[Parameter]:
    return [
        Parameter("friction", ("gait", "friction"), "gait.friction_coefficient", "1", 0.05, 2.0,
                  "friction coefficient of the ground (7.21)", homotopy_step=0.05, default=0.65),
        Parameter("eps_pass", ("gait", "eps_pass"), "gait.eps_pass", "1", 1e-4, 0.99,
                  "largest passive force at the start of the cycle (7.19)", homotopy_step=0.05, default=0.1),
        Parameter("duration_weight", ("gait", "duration_weight"), "gait.duration_weight", "1/s", 0.0, 10.0,
                  "weight of the cycle duration in the cost (7.31)", homotopy_step=0.02, default=0.1,
                  fit=(0.01, 1.0)),
        Parameter("x_end", ("gait", "x_end"), "gait.x_end_m", "m", 0.1, 2.5,
                  "stride length (7.26)", homotopy_step=0.05, default=0.9, fit=(0.3, 1.8)),
        Parameter("angle_bound", ("gait", "angle_bound"), "gait.angle_bound_rad", "rad", 0.5, math.pi,
                  "bound on every angle (7.29)", in_graph=False, default=3.0),
        Parameter("velocity_bound", ("gait", "velocity_bound"), "gait.velocity_bound", "rad/s", 1.0, 100.0,
                  "bound on every velocity (7.30)", in_graph=False, default=10.0),
        Parameter("hip_offset", ("hip_offset",), "hip_offset_m", "m", -0.5, 0.5,
                  "out-of-plane offset of the hips (Table 7.2; no effect on the planar gait)", in_graph=False,
                  default=0.08091),
    ]


REGISTRY: tuple[Parameter, ...] = (*_segment_params(), *_joint_params(), *_gait_params())
BY_NAME: dict[str, Parameter] = {p.name: p for p in REGISTRY}
THETA: tuple[Parameter, ...] = tuple(p for p in REGISTRY if p.in_graph)
"""The NLP parameter vector θ of (7.32), in this order."""
THETA_INDEX: dict[str, int] = {p.name: i for i, p in enumerate(THETA)}
BOUND_NAMES = tuple(f"{j}_{b}" for j in JOINTS for b in ("lower", "upper"))
"""The eight virtual range-of-motion bounds b_i, b̄_i of (4.17)."""
INTERVENABLE: tuple[str, ...] = tuple(
    p.name for p in REGISTRY
    if p.in_graph and (p.path[0] in JOINTS or (p.path[0] in SEGMENT_NAMES and p.path[1] in ("mass", "length")))
)
"""What an intervention may change: every joint constant (virtual bounds, strength, damping,
passive stiffness) and every segment's mass and length."""


CALIBRATABLE: tuple[str, ...] = tuple(p.name for p in REGISTRY if p.in_graph and p.fit is not None)
"""What a calibration to a measured gait may fit (each with its search range ``fit``): the virtual
bounds, the stride length and the duration weight."""
CALIBRATION_DEFAULT = ("knee_left_lower", "knee_right_lower")


def parameter(name: str, field_name: str = "parameters", allowed: tuple[str, ...] = INTERVENABLE) -> Parameter:
    """The registry entry ``name`` if it is one of ``allowed``; ValueError naming ``field_name``
    and the valid names otherwise."""
    if name not in BY_NAME or name not in allowed:
        what = "unknown parameter" if name not in BY_NAME else "a parameter that cannot be chosen here:"
        raise ValueError(f"{field_name}: {what} {name!r}; choose from {', '.join(allowed)}")
    return BY_NAME[name]


def to_units(names: tuple[str, ...] | list[str], values: tuple[float, ...] | list[float]) -> list[float]:
    """Solver values (SI, rad) of the parameters ``names`` in their registry units (degrees for
    angles): what every ``*_deg`` field of a result holds, rounded to 6 decimals."""
    return [round(BY_NAME[n].to_unit(v), 6) for n, v in zip(names, values, strict=True)]


def unit_symbol(name: str) -> str:
    """How a value of parameter ``name`` is written after its number: "°" for angles (and for a
    name outside the registry, an angle of the examples), else a space and the unit."""
    par = BY_NAME.get(name)
    return "°" if par is None or par.angle else f" {par.unit}"


def per_unit(names: tuple[str, ...] | list[str], derivative: Iterable[float]) -> dict[str, float]:
    """A derivative with respect to the solver's values (per rad, per SI unit) as name → per unit
    of each parameter (per degree for angles)."""
    return {n: float(d) / BY_NAME[n].to_unit(1.0) for n, d in zip(names, derivative, strict=True)}


def describe(names: tuple[str, ...] | list[str], values: tuple[float, ...] | list[float]) -> str:
    """Solver values of the parameters ``names`` in their units: 'knee_left_lower = 5°, …'."""
    out = []
    for n, v in zip(names, values, strict=True):
        par = BY_NAME[n]
        out.append(f"{n} = {par.to_unit(v):.4g}{'°' if par.angle else ' ' + par.unit}")
    return ", ".join(out)


def index(name: str) -> int:
    """Position of ``name`` in θ."""
    return THETA_INDEX[name]
