"""What the ``gaitplan`` commands share: argument parsing, loading a patient, building the OCP."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from typing import Any

from .model.patient import PatientModel
from .ocp.gait_ocp import GaitOCP, OCPOptions


def parse_deg(text: str, option: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{option}: expected numbers like 5,5, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{option}: values must be finite, got {text!r}")
    return values


def load_patient(path: str) -> PatientModel:
    try:
        return PatientModel.load(path)
    except FileNotFoundError:
        raise SystemExit(f"gaitplan: error: PATIENT: no such file {path!r}") from None
    except (ValueError, json.JSONDecodeError) as e:
        raise SystemExit(f"gaitplan: error: {path}: {e}") from None


def build_ocp(model: PatientModel, args: argparse.Namespace) -> GaitOCP:
    opts = OCPOptions(n_intervals=args.intervals, substeps=args.substeps, compile=not args.no_compile,
                      threads=args.threads)
    if not args.json:
        print("building the gait OCP (first time for this model: compiling, about two minutes) ...",
              file=sys.stderr, flush=True)
    return GaitOCP(model, opts)


def progress_printer(args: argparse.Namespace) -> Callable[[dict[str, Any]], None] | None:
    if args.json:
        return None
    return lambda ev: print(f"  {ev.get('message', ev)}", file=sys.stderr, flush=True)


def p_rad(model: PatientModel, deg: tuple[float, ...], option: str) -> tuple[float, ...]:
    p = tuple(math.radians(v) for v in deg)
    try:
        model.with_p(p)
    except ValueError as e:
        raise SystemExit(f"gaitplan: error: {option}: {e}") from None
    return p
