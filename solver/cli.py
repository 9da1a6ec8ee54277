"""The ``gaitplan`` command line: solve the gait OCP (7.32) and predict an intervention's outcome."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .cli_analyses import add_commands
from .cli_calibration import add_calibration_commands
from .cli_common import (
    add_intervention_options,
    build_ocp,
    intervention_values,
    load_patient,
    parse_deg,
    progress_printer,
)
from .cli_switched import add_switched_commands
from .export.opensim_mot import to_mot
from .homotopy.patient_gait import Prediction, gait_at, solve_cold, solve_preop
from .model.parameters import BY_NAME, describe
from .ocp.solution import json_safe


def _print_solution(title: str, s: Mapping[str, Any]) -> None:
    print(f"{title}: {s['status']} ({s['reason']})")
    internal = [BY_NAME[n].to_internal(v) for n, v in zip(s["parameters"], s["p_deg"], strict=True)]
    print(f"  p: {describe(s['parameters'], internal)}")
    print(f"  objective φ = {s['objective']:.4f}   T1 = {s['T1']:.3f} s   T2 − T1 = {s['T2_minus_T1']:.3f} s")
    print(f"  iterations {s['iterations']}, max constraint violation {s['max_constraint_violation']:.2e}")


def cmd_solve(args: argparse.Namespace) -> int:
    model = load_patient(args.patient, args)
    p = intervention_values(model, args, "p", required=False) or model.p()
    t0 = time.perf_counter()
    ocp = build_ocp(model, args)
    build_s = time.perf_counter() - t0
    if args.cold:
        sol = solve_cold(ocp, p)
        pred = Prediction(preop=sol, nominal=sol, homotopy=None, wall_s=sol.wall_s)
    else:
        pred = gait_at(ocp, p, progress=progress_printer(args))
    out: dict[str, Any] = {**pred.summary()}
    out.update({"wall_s": time.perf_counter() - t0, "build_s": build_s, "cold": bool(args.cold),
                "iterations": pred.nominal.iterations})
    if args.mot and pred.nominal.success:
        Path(args.mot).write_text(to_mot(pred.nominal, model.name))
        out["mot"] = args.mot
    if args.json:
        print(json.dumps(json_safe(out), allow_nan=False))
    else:
        _print_solution("gait", out)
        print(f"  wall {out['wall_s']:.1f} s (build {build_s:.1f} s)")
    return 0 if pred.status == "success" else 1


def cmd_predict(args: argparse.Namespace) -> int:
    model = load_patient(args.patient, args)
    p_nom = intervention_values(model, args, "nominal", required=True)
    assert p_nom is not None
    if args.steps < 1:
        raise SystemExit("gaitplan: error: --steps: must be at least 1")
    t0 = time.perf_counter()
    ocp = build_ocp(model, args)
    build_s = time.perf_counter() - t0
    progress = progress_printer(args)
    preop = solve_preop(ocp, progress=progress)
    pred = gait_at(ocp, p_nom, preop=preop, steps=args.steps, progress=progress)
    out: dict[str, Any] = {**pred.summary()}
    out.update({"wall_s": time.perf_counter() - t0, "build_s": build_s})
    if args.json:
        print(json.dumps(json_safe(out), allow_nan=False))
    else:
        _print_solution("pre-operative gait g(p_pre)", out["preop"])
        _print_solution("predicted post-operative gait g(p_nom)", out)
        if pred.preop.success and pred.nominal.success:
            d = pred.nominal.objective - pred.preop.objective
            print(f"  change of φ: {d:+.4f} ({100 * d / pred.preop.objective:+.1f} %; lower is better)")
        print(f"  {out['homotopy_solves']} homotopy solves; wall {out['wall_s']:.1f} s (build {build_s:.1f} s)")
    return 0 if pred.status == "success" else 1


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gaitplan", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("patient", metavar="PATIENT.json")
        p.add_argument("--json", action="store_true", help="print one JSON object")
        p.add_argument("--intervals", type=int, default=10, help="shooting intervals per phase (10)")
        p.add_argument("--substeps", type=int, default=4, help="RK4 substeps per interval (4)")
        p.add_argument("--no-compile", action="store_true", help="do not compile the dynamics to C")
        p.add_argument("--threads", type=int, default=2, help="threads evaluating the intervals (2)")

    s = sub.add_parser("solve", help="solve (7.32) for the patient at p (default p_pre)")
    common(s)
    add_intervention_options(s, nominal=False, box=False)
    s.add_argument("--p", type=lambda t: parse_deg(t, "--p"), metavar="V,V", help="p in each parameter's unit")
    s.add_argument("--p-deg", type=lambda t: parse_deg(t, "--p-deg"), metavar="L,R", help="p in degrees")
    s.add_argument("--cold", action="store_true", help="solve from the kinematic guess, no homotopy")
    s.add_argument("--mot", metavar="FILE", help="also write the gait as an OpenSim .mot (gait2392 coordinates)")
    s.set_defaults(func=cmd_solve)

    p = sub.add_parser("predict", help="nominal prediction g(p_nom) by homotopy from p_pre")
    common(p)
    add_intervention_options(p, box=False)
    p.add_argument("--steps", type=int, default=4, help="homotopy steps n_s (4)")
    p.set_defaults(func=cmd_predict)
    add_commands(sub, common, parse_deg)
    add_calibration_commands(sub, common)
    add_switched_commands(sub)
    return ap


def attach_negative_values(argv: list[str]) -> list[str]:
    """``--box-deg -20:10`` as ``--box-deg=-20:10``: argparse takes a value that starts with '-'
    and is not a plain number (``-20:10``, ``-5,-5``) for an option and stops with "expected one
    argument". No option of ours is a dash and a digit, and no positional (a file) starts so."""
    out: list[str] = []
    for tok in argv:
        prev = out[-1] if out else ""
        if prev.startswith("--") and "=" not in prev and len(tok) > 1 and tok[0] == "-" and tok[1].isdigit():
            out[-1] = f"{prev}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(attach_negative_values(sys.argv[1:] if argv is None else argv))
    try:
        return args.func(args)
    except ValueError as e:
        print(f"gaitplan: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
