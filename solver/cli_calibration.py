"""``gaitplan patient --exam`` and ``gaitplan calibrate``: from the clinic's data to a patient."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .calibration.fit import EVALUATIONS_RANGE, MAX_EVALUATIONS, calibrate, check_fit, check_max_evaluations
from .cli_common import build_ocp, load_patient, progress_printer
from .homotopy.patient_gait import solve_preop
from .measured.read import FORMATS, read_gait_file
from .model.anthropometry import patient_from_exam
from .model.exam import Exam
from .model.parameters import BY_NAME, CALIBRATABLE, CALIBRATION_DEFAULT
from .ocp.solution import json_safe


def cmd_patient(args: argparse.Namespace) -> int:
    try:
        data = json.loads(Path(args.exam).read_text())
    except FileNotFoundError:
        raise ValueError(f"--exam: no such file {args.exam!r}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"--exam: not JSON ({e})") from None
    text = json.dumps(patient_from_exam(Exam.parse(data)).to_dict(), indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(text)
    return 0


def _fmt(name: str, v: float) -> str:
    par = BY_NAME[name]
    return f"{v:.4g}°" if par.angle else f"{v:.4g} {par.unit}"


def cmd_calibrate(args: argparse.Namespace) -> int:
    patient = load_patient(args.patient)
    fit = tuple(n.strip() for n in args.fit.split(",")) if args.fit else CALIBRATION_DEFAULT
    names = check_fit(patient, fit, "--fit")
    check_max_evaluations(args.max_evaluations, "--max-evaluations")
    gait = read_gait_file(args.gait)
    t0 = time.perf_counter()
    ocp = build_ocp(patient.with_parameters(names), args)
    progress = progress_printer(args)
    preop = solve_preop(ocp, progress=progress)
    res = calibrate(ocp, gait, patient=patient, preop=preop, max_evals=args.max_evaluations, progress=progress)
    out: dict[str, Any] = {**res.summary(), "build_s": ocp.build_s, "wall_s": time.perf_counter() - t0,
                           "calibration_wall_s": res.result["wall_s"], "measured": gait.summary()}
    out["lower_level_solves"] += 1  # the gait at the start, solved above
    if args.out and res.model is not None:
        Path(args.out).write_text(json.dumps(res.model.to_dict(), indent=2) + "\n")
    if args.json:
        print(json.dumps(json_safe(out), allow_nan=False))
    else:
        print(f"calibration: {out['status']} {out['reason']}")
        for n in names:
            print(f"  {n}: {_fmt(n, out['start'][n])} → {_fmt(n, out['fitted'][n])}")
        print("  RMS to the measured gait: " + ", ".join(f"{k} {v:.2f}°" for k, v in out["rms_deg"].items()))
        print(f"  {out['message']}")
        print(f"  {out['lower_level_solves']} lower-level solves, {out['upper_level_evaluations']} BOBYQA "
              f"evaluations; wall {out['wall_s']:.1f} s")
        if args.out:
            print(f"  calibrated patient written to {args.out}")
        else:
            print(json.dumps(out["calibrated_patient"], indent=2))
    return 0 if res.status == "success" else 1


def add_calibration_commands(sub: Any, common: Callable[[argparse.ArgumentParser], None]) -> None:
    p = sub.add_parser("patient", help="a patient JSON from a physical exam (anthropometry of children)")
    p.add_argument("--exam", required=True, metavar="EXAM.json", help="the exam (solver/model/exam.py)")
    p.add_argument("--out", metavar="PATIENT.json", help="write the patient here instead of printing it")
    p.set_defaults(func=cmd_patient)

    c = sub.add_parser("calibrate", help="fit patient parameters so that its gait matches a measured gait")
    common(c)
    c.add_argument("--gait", required=True, metavar="FILE", help="the measured gait: " + ", ".join(FORMATS))
    c.add_argument("--fit", metavar="NAME,NAME", help="registry names to fit (default "
                   f"{','.join(CALIBRATION_DEFAULT)}; any of {', '.join(CALIBRATABLE)})")
    c.add_argument("--max-evaluations", type=int, default=MAX_EVALUATIONS,
                   help="BOBYQA evaluations at most ({}; {}–{})".format(MAX_EVALUATIONS, *EVALUATIONS_RANGE))
    c.add_argument("--out", metavar="PATIENT.json", help="write the calibrated patient here")
    c.set_defaults(func=cmd_calibrate)
