"""What the ``gaitplan`` commands share: argument parsing, loading a patient, building the OCP."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, overload

from .bilevel.box import Box, parse_box
from .model.anthropometry import patient_from_exam
from .model.exam import Exam
from .model.parameters import BY_NAME, parameter
from .model.patient import PatientModel
from .ocp.gait_ocp import GaitOCP
from .ocp.options import OCPOptions
from .summaries import Progress


def parse_deg(text: str, option: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{option}: expected numbers like 5,5, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{option}: values must be finite, got {text!r}")
    return values


def parse_checked(check: Callable[[float, str], float], option: str) -> Callable[[str], float]:
    """An argparse ``type``: the number ``check(value, option)`` accepts, else exit 2 with its words."""
    def parse(text: str) -> float:
        try:
            return check(float(text), option)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e) if option in str(e) else f"{option}: expected a number, "
                                             f"got {text!r}") from None
    return parse


def load_patient(path: str, args: argparse.Namespace | None = None) -> PatientModel:
    """The patient file — the model's JSON form (it has ``segments``), or a physical exam
    (``model/exam.py``; any of its fields and no ``segments``), from which the model is built as
    ``gaitplan patient --exam`` builds it — with the intervention parameters
    of ``--parameters`` if given (exit 2 naming the field otherwise)."""
    try:
        data = json.loads(Path(path).read_text())
        is_exam = isinstance(data, dict) and "segments" not in data and not data.keys().isdisjoint(Exam.model_fields)
        model = patient_from_exam(Exam.parse(data)) if is_exam else PatientModel.from_dict(data)
    except FileNotFoundError:
        raise ValueError(f"PATIENT: no such file {path!r}") from None
    except (ValueError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: {e}") from None
    names = getattr(args, "parameters", None)
    if names:
        chosen = tuple(n.strip() for n in names.split(","))
        for n in chosen:
            parameter(n, "--parameters")  # what an intervention may change, as the service's
        try:
            model = model.with_parameters(chosen)
        except ValueError as e:
            raise ValueError(f"--parameters: {e}") from None
    return model


def add_intervention_options(p: argparse.ArgumentParser, nominal: bool = True, box: bool = True) -> None:
    """``--parameters`` with ``--nominal``/``--box`` in the parameters' units, beside the
    angle-only ``--nominal-deg``/``--box-deg``."""
    p.add_argument("--parameters", metavar="NAME,NAME", help="registry names of the intervention parameters "
                   "(default: the patient file's), e.g. knee_left_lower,knee_left_tau_max")
    if nominal:
        p.add_argument("--nominal", type=lambda t: parse_deg(t, "--nominal"), metavar="V,V",
                       help="the plan p_nom, in each parameter's unit")
        p.add_argument("--nominal-deg", type=lambda t: parse_deg(t, "--nominal-deg"), metavar="L,R",
                       help="the plan p_nom in degrees (angle parameters)")
    if box:
        p.add_argument("--box", metavar="LO:HI,LO:HI", help="Ω_p in each parameter's unit")
        p.add_argument("--box-deg", metavar="LO:HI,LO:HI", help="Ω_p in degrees (angle parameters)")


def _given(args: argparse.Namespace, name: str, required: bool) -> tuple[Any, bool] | None:
    """The value of ``--name`` or ``--name-deg`` (as argparse parsed it) and whether it was the latter."""
    plain, deg = getattr(args, name, None), getattr(args, f"{name}_deg", None)
    flag = f"--{name.replace('_', '-')}"
    if plain is not None and deg is not None:
        raise ValueError(f"{flag}: give {flag} or {flag}-deg, not both")
    if plain is None and deg is None:
        if required:
            raise ValueError(f"{flag}: required (or {flag}-deg for angles)")
        return None
    return (deg, True) if deg is not None else (plain, False)


@overload
def intervention_values(model: PatientModel, args: argparse.Namespace, name: str, required: Literal[True]
                        ) -> tuple[float, ...]: ...
@overload
def intervention_values(model: PatientModel, args: argparse.Namespace, name: str, required: bool
                        ) -> tuple[float, ...] | None: ...


def intervention_values(model: PatientModel, args: argparse.Namespace, name: str, required: bool
                        ) -> tuple[float, ...] | None:
    """``--nominal``/``--p`` (units) or ``--nominal-deg``/``--p-deg`` as solver values, checked."""
    given = _given(args, name, required)
    if given is None:
        return None
    values, deg = given
    flag = f"--{name.replace('_', '-')}{'-deg' if deg else ''}"
    pars = [BY_NAME[n] for n in model.parameters]
    if deg and not all(p.angle for p in pars):
        raise ValueError(f"{flag}: {', '.join(p.name for p in pars if not p.angle)} "
                         f"not an angle; use --{name.replace('_', '-')}")
    vals = tuple(values)
    if len(vals) != len(pars):
        raise ValueError(f"{flag}: expected {len(pars)} values ({', '.join(model.parameters)}), "
                         f"got {len(vals)}")
    p = tuple(par.to_internal(v) for par, v in zip(pars, vals, strict=True))
    try:
        model.with_p(p)
    except ValueError as e:
        raise ValueError(f"{flag}: {e}") from None
    return p


@overload
def intervention_box(model: PatientModel, args: argparse.Namespace, required: Literal[True] = ...) -> Box: ...
@overload
def intervention_box(model: PatientModel, args: argparse.Namespace, required: bool) -> Box | None: ...


def intervention_box(model: PatientModel, args: argparse.Namespace, required: bool = True) -> Box | None:
    """``--box`` (units) or ``--box-deg`` as a Box in solver units."""
    given = _given(args, "box", required)
    if given is None:
        return None
    text, deg = given
    flag = "--box-deg" if deg else "--box"
    try:
        box = parse_box(str(text), flag)
        units = [BY_NAME[n] for n in model.parameters]
        if box.dim != len(units):
            raise ValueError(f"{flag}: expected {len(units)} intervals ({', '.join(model.parameters)}), got {box.dim}")
        if deg and not all(p.angle for p in units):
            raise ValueError(f"{flag}: {', '.join(p.name for p in units if not p.angle)} not an angle; use --box")
        return Box(tuple(p.to_internal(v) for p, v in zip(units, box.lower, strict=True)),
                   tuple(p.to_internal(v) for p, v in zip(units, box.upper, strict=True)))
    except ValueError as e:
        raise ValueError(f"{e}") from None


def build_ocp(model: PatientModel, args: argparse.Namespace) -> GaitOCP:
    opts = OCPOptions(n_intervals=args.intervals, substeps=args.substeps, compile=not args.no_compile,
                      threads=args.threads)
    ocp = GaitOCP(model, opts)
    if not args.json and not ocp.solvers_cached():
        print("compiling the gait OCP for this machine (once per model topology, about two minutes) ...",
              file=sys.stderr, flush=True)
    return ocp


def progress_printer(args: argparse.Namespace) -> Progress | None:
    if args.json:
        return None
    return lambda ev: print(f"  {ev.get('message', ev)}", file=sys.stderr, flush=True)
