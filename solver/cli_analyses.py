"""``gaitplan worst-case | best-treatment | classical | rocket-car``: the questions of Section 4.2."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Mapping
from typing import Any

from .bilevel.assessment import ASSESSMENT_NAMES
from .bilevel.classical import classical
from .bilevel.gradient import METHOD_HELP, Method
from .bilevel.starts import n_starts
from .bilevel.training import AT_EVALUATION_LIMIT, DEFAULT_REL_TOL, check_rel_tol
from .bilevel.worst_case import analyse, analysis_sensitivity, gait_sweep, validate_analysis
from .cli_common import (
    add_intervention_options,
    build_ocp,
    intervention_box,
    intervention_values,
    load_patient,
    parse_checked,
    progress_printer,
)
from .model.parameters import to_units, unit_symbol
from .ocp.solution import json_safe
from .problems.rocket_car_robust import APPROACHES, analyse_rocket_car
from .summaries import UpperLevel


def _emit(args: argparse.Namespace, out: Mapping[str, Any], text: list[str]) -> None:
    if args.json:
        print(json.dumps(json_safe(out), allow_nan=False))
    else:
        print("\n".join(text))


def _fmt_deg(p: list[float] | None, names: list[str] | None = None) -> str:
    """p in its parameters' units (results' ``*_deg`` fields); degrees when ``names`` is None."""
    if p is None:
        return "—"
    units = [unit_symbol(n) for n in names or []]
    return ", ".join(f"{v:.4g}{units[i] if names else '°'}" for i, v in enumerate(p))


def cmd_worst_case(args: argparse.Namespace, kind: str = "worst_case") -> int:
    model = load_patient(args.patient, args)
    box = intervention_box(model, args)
    nominal = intervention_values(model, args, "nominal", required=kind == "worst_case")
    validate_analysis(model, box, kind, nominal, args.assessment, "--box-deg" if args.box_deg else "--box",
                      "--nominal-deg" if getattr(args, "nominal_deg", None) else "--nominal")
    n_starts(box.dim, args.starts)
    t0 = time.perf_counter()
    ocp = build_ocp(model, args)
    build_s = time.perf_counter() - t0
    res = analyse(ocp, box, kind, nominal, args.assessment, args.starts, progress=progress_printer(args),
                  rel_tol=args.rel_tol, method=args.method)
    out: dict[str, Any] = {**res.summary(), "build_s": build_s, "wall_s": time.perf_counter() - t0}
    t1 = time.perf_counter()
    out |= analysis_sensitivity(ocp, res)
    out["sensitivity_s"] = time.perf_counter() - t1
    key = "worst" if kind == "worst_case" else "best"
    a = out["assessment"]
    text = [
        f"{kind.replace('_', ' ')}: {out['status']}" + (f" {out['reason']}" if out["reason"] else ""),
        f"  assessment: {a['name']} ({a['unit']}; {a['worse']} is worse)",
        f"  p_pre = {_fmt_deg(out['p_preop_deg'], out['parameters'])}: φ = {out['phi_preop']:.4f}",
        f"  start p = {_fmt_deg(out['p_nominal_deg'], out['parameters'])}: φ = {out['phi_nominal']:.4f}",
        f"  {key} p = {_fmt_deg(out[f'p_{key}_deg'], out['parameters'])}: φ = {out[f'phi_{key}']:.4f}",
        f"  verdict: {out['verdict']} (margin {out['margin']:+.4f})",
        f"  {out['method']}: {_count(out['lower_level_solves'], 'lower-level solve')}"
        + (f" ({out['lower_level_failures']} found no gait)" if out.get("lower_level_failures") else "")
        + f", {_count(out['homotopy_solves'], 'homotopy solve')}; starts agree: {out['starts_agree']}; "
        f"wall {out['wall_s']:.1f} s",
        *(f"  at the {'start' if role == 'nominal' else role} ({_fmt_deg(sens['p_deg'], out['parameters'])}): "
          + ", ".join(f"dφ/d {n} = {v:+.4g}{'' if a['unit'] == '1' else ' ' + a['unit']} per {_per(n)}"
                      for n, v in sens["phi"].items())
          + "; walking speed " + ", ".join(f"{v:+.3g} m/s per {_per(n)} of {n}"
                                           for n, v in sens["per_unit"]["walking_speed"].items())
          for role, sens in out["sensitivity"].items()),
        *(f"  at the {'start' if role == 'nominal' else role}: no sensitivities ({why})"
          for role, why in out.get("sensitivity_errors", {}).items()),
        *_start_notes(out),
    ]
    _emit(args, out, text)
    return 0 if res.status == "success" else 1


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _per(name: str) -> str:
    """The unit of parameter ``name`` after "per": a compound one in parentheses ("per (s/rad)")."""
    u = unit_symbol(name).strip()
    return f"({u})" if "/" in u else u


def _start_notes(out: dict[str, Any]) -> list[str]:
    """A line per start whose answer needs a caveat: why the gradients were doubted (its
    ``method_note``), and a stop at the limit of evaluations."""
    lines = []
    for k, st in enumerate(out["starts"]):
        head = f"  start {k + 1} ({_fmt_deg(st['start_deg'], out['parameters'])}), {st['method']}: "
        if st["method_note"]:
            kept = st["method"] == UpperLevel.gradient
            lines.append(head + st["method_note"] + ("; the gradient's answer was kept, and --method auto or bobyqa "
                                                     "would search on" if kept else ""))
        if st["nlopt_result"] == AT_EVALUATION_LIMIT:
            lines.append(head + "stopped at its limit of evaluations before it converged; the answer is the best "
                         "point so far")
    return lines


def cmd_best_treatment(args: argparse.Namespace) -> int:
    return cmd_worst_case(args, "best_treatment")


def cmd_sweep(args: argparse.Namespace) -> int:
    model = load_patient(args.patient, args)
    box = intervention_box(model, args)
    nominal = intervention_values(model, args, "nominal", required=False)
    validate_analysis(model, box, "best_treatment", nominal, args.assessment)
    t0 = time.perf_counter()
    ocp = build_ocp(model, args)
    res = gait_sweep(ocp, box, args.points, nominal, args.assessment, progress=progress_printer(args))
    out = res.summary(lambda p: to_units(model.parameters, p)) | {"wall_s": time.perf_counter() - t0}
    text = [f"sweep of {out['assessment']['name']} over {args.box or args.box_deg}: {out['status']} {out['reason']}"]
    text += [f"  p = {_fmt_deg(q['p'], list(model.parameters))}: {q['value']:.5g} ({q['status']})"
             for q in out["points"]]
    text.append(f"  worst: {out['worst']}; wall {out['wall_s']:.1f} s")
    _emit(args, out, text)
    return 0 if res.status == "success" else 1


def cmd_classical(args: argparse.Namespace) -> int:
    model = load_patient(args.patient, args)
    box = intervention_box(model, args)
    nominal = intervention_values(model, args, "nominal", required=True)
    validate_analysis(model, box, "worst_case", nominal, "objective")
    t0 = time.perf_counter()
    ocp = build_ocp(model, args)
    out = classical(ocp, box, nominal, samples=args.samples, progress=progress_printer(args), method=args.method)
    out["wall_s"] = time.perf_counter() - t0
    tr = out["training"]
    text = [
        f"classical robust approach (6.7): {out['status']} — {out['reason']}",
        f"  feasible: {out.get('feasible')}; φ_classical = {out.get('phi_classical')}",
        f"  Training Approach worst case: p = {_fmt_deg(tr.get('p_worst_deg'), out.get('parameters'))}, "
        f"φ = {tr.get('phi_worst')}",
        f"  gap (Prop. 6.2, ≥ 0): {out.get('gap_to_training')}; wall {out['wall_s']:.1f} s",
    ]
    _emit(args, out, text)
    return 0 if out["status"] == "success" else 1


def cmd_rocket_car(args: argparse.Namespace) -> int:
    out = analyse_rocket_car(args.lower, args.upper, args.approach, args.intervals, args.samples)
    text = [
        f"rocket car (6.9), {args.approach} on Ω_p = [{args.lower:g}, {args.upper:g}]: {out['status']}",
        f"  feasible: {out['feasible']}; T = {out['T']}; closed form {out.get('T_closed_form')}",
        f"  worst p = {out['p_worst']}",
    ]
    _emit(args, out, text)
    return 0 if out["status"] in ("success", "infeasible") else 1


def method_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", default=Method.auto.value, choices=[m.value for m in Method], help=METHOD_HELP)


def add_commands(sub: Any, common: Any, parse_deg: Any) -> None:
    def bilevel_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--assessment", default="objective", choices=ASSESSMENT_NAMES,
                       help="what φ(g(p)) assesses (objective)")
        p.add_argument("--starts", default="1", help="upper-level starts: K, corners, centre or grid:K (1 = p_nom)")
        p.add_argument("--rel-tol", type=parse_checked(check_rel_tol, "--rel-tol"), default=DEFAULT_REL_TOL,
                       help=f"BOBYQA's relative tolerance ({DEFAULT_REL_TOL:g})")
        method_option(p)

    w = sub.add_parser("worst-case", help="worst outcome over Ω_p (Training Approach)")
    common(w)
    add_intervention_options(w)
    bilevel_options(w)
    w.set_defaults(func=cmd_worst_case)

    b = sub.add_parser("best-treatment", help="best intervention over the admissible box I_p")
    common(b)
    add_intervention_options(b, nominal=False)
    bilevel_options(b)
    b.set_defaults(func=cmd_best_treatment)

    s = sub.add_parser("sweep", help="φ(g(p)) over a grid of the box (Fig. 7.13)")
    common(s)
    add_intervention_options(s)
    s.add_argument("--points", type=int, default=5, help="grid points per axis (5)")
    s.add_argument("--assessment", default="objective", choices=ASSESSMENT_NAMES)
    s.set_defaults(func=cmd_sweep)

    c = sub.add_parser("classical", help="classical robust approach (6.7) and its gap to the Training Approach")
    common(c)
    add_intervention_options(c)
    c.add_argument("--samples", type=int, default=0, help="interior scenarios besides the vertices (0)")
    method_option(c)
    c.set_defaults(func=cmd_classical)

    r = sub.add_parser("rocket-car", help="the rocket car (6.9) benchmark against its closed forms")
    r.add_argument("--lower", type=float, required=True)
    r.add_argument("--upper", type=float, required=True)
    r.add_argument("--approach", choices=APPROACHES, default="training")
    r.add_argument("--intervals", type=int, default=64)
    r.add_argument("--samples", type=int, default=0)
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_rocket_car)
