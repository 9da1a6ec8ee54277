"""An intervention: a named subset of the registry, the plan p_nom and the uncertainty set Ω_p.

Values are in each parameter's registry unit (degrees for angles, kg, m, N·m, …); the solver
works in SI and rad (``nominal_internal``, ``box_internal``). The older angle-only form with
``p_nominal_deg``/``box_deg`` is read as well.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..bilevel.box import Box
from .parameters import BY_NAME, parameter


def _as_lists(v: Any) -> Any:
    return [_as_lists(x) for x in v] if isinstance(v, (list, tuple)) else v


@dataclass(frozen=True)
class Intervention:
    parameters: tuple[str, ...]
    p_nominal: tuple[float, ...]
    box: tuple[tuple[float, float], ...]
    assessment: str = "objective"

    def __post_init__(self) -> None:
        for n in self.parameters:
            parameter(n)
        if len(self.box) != len(self.parameters):
            raise ValueError(f"box: expected {len(self.parameters)} intervals ({', '.join(self.parameters)}), "
                             f"got {len(self.box)}")
        if len(self.p_nominal) != len(self.parameters):
            raise ValueError(f"p_nominal: expected {len(self.parameters)} values ({', '.join(self.parameters)}), "
                             f"got {len(self.p_nominal)}")
        for i, (name, (lo, hi)) in enumerate(zip(self.parameters, self.box, strict=True)):
            if lo > hi:
                unit = "°" if BY_NAME[name].angle else f" {BY_NAME[name].unit}"
                raise ValueError(f"box[{i}]: lower bound {lo:g}{unit} above upper bound {hi:g}{unit} of {name} "
                                 "(inverted box)")

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(BY_NAME[n].unit for n in self.parameters)

    @property
    def angles_only(self) -> bool:
        return all(BY_NAME[n].angle for n in self.parameters)

    def nominal_internal(self) -> tuple[float, ...]:
        return tuple(BY_NAME[n].to_internal(v) for n, v in zip(self.parameters, self.p_nominal, strict=True))

    def box_internal(self) -> Box:
        pars = [BY_NAME[n] for n in self.parameters]
        return Box(tuple(p.to_internal(lo) for p, (lo, _) in zip(pars, self.box, strict=True)),
                   tuple(p.to_internal(hi) for p, (_, hi) in zip(pars, self.box, strict=True)))

    @classmethod
    def from_spec(cls, spec: dict[str, Any], default_parameters: tuple[str, ...] | list[str] = ()) -> Intervention:
        """From the JSON form: ``parameters`` (default: the model's), ``p_nominal`` and ``box``
        in the parameters' units, or ``p_nominal_deg``/``box_deg`` when every parameter is an angle."""
        names = tuple(spec.get("parameters") or default_parameters)
        for n in names:
            parameter(n)
        deg = spec.get("p_nominal") is None and spec.get("box") is None
        for plain, in_deg in (("p_nominal", "p_nominal_deg"), ("box", "box_deg")):
            # The stored form repeats angle values under both names; a request giving both must agree.
            if not deg and spec.get(in_deg) is not None and _as_lists(spec[in_deg]) != _as_lists(spec.get(plain)):
                raise ValueError(f"{in_deg}: give {plain} or {in_deg}, not both with other values")
        if deg:
            if spec.get("p_nominal_deg") is None or spec.get("box_deg") is None:
                raise ValueError("p_nominal: give p_nominal and box (or p_nominal_deg and box_deg for angles)")
            not_angles = [n for n in names if not BY_NAME[n].angle]
            if not_angles:
                raise ValueError(f"box_deg: {', '.join(not_angles)} {'is' if len(not_angles) == 1 else 'are'} not "
                                 "an angle; give p_nominal and box in the parameters' units")
            nominal, box = spec["p_nominal_deg"], spec["box_deg"]
        else:
            if spec.get("p_nominal") is None or spec.get("box") is None:
                raise ValueError("p_nominal: give both p_nominal and box")
            nominal, box = spec["p_nominal"], spec["box"]
        try:
            return cls(parameters=names, p_nominal=tuple(float(v) for v in nominal),
                       box=tuple((float(lo), float(hi)) for lo, hi in box),
                       assessment=spec.get("assessment", "objective"))
        except ValueError as e:
            field, _, msg = str(e).partition(": ")
            name, index = field.split("[", 1) if "[" in field else (field, "")
            renamed = f"{name}_deg" + (f"[{index}" if index else "")
            raise ValueError(f"{renamed}: {msg}" if deg and name in ("p_nominal", "box") else str(e)) from None

    def to_spec(self) -> dict[str, Any]:
        """The stored form: units beside the values; the angle-only form keeps its ``_deg`` names too."""
        out: dict[str, Any] = {"parameters": list(self.parameters), "units": list(self.units),
                               "p_nominal": list(self.p_nominal), "box": [list(b) for b in self.box],
                               "assessment": self.assessment}
        if self.angles_only:
            out["p_nominal_deg"], out["box_deg"] = out["p_nominal"], out["box"]
        return out
