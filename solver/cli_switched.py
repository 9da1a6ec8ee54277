"""``gaitplan switched-walker``: the free-phase walk of Section 7.1 (Chapter 5's switched OCP)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import Any

from .ocp.solution import json_safe
from .problems.multistage_walker import solve_multistage
from .problems.switched_walker import T_F_THESIS, WALKER_OPTIONS, switched_summary, switched_walker
from .switched.indicators import INDICATORS


def cmd_switched_walker(args: argparse.Namespace) -> int:
    opts = dataclasses.replace(WALKER_OPTIONS, theta_upper_bounds=not args.thesis_relaxation,
                               gamma0=args.gamma0, rho=args.rho, gamma_acc=args.gamma_acc)
    progress = None if args.json else (lambda ev: print(f"  {ev['message']}", file=sys.stderr, flush=True))
    res = switched_walker(args.indicators, opts, progress, steps=args.steps)
    out: dict[str, Any] = {**switched_summary(res)}
    if args.compare and res.mode_sequence:
        fixed = solve_multistage("fixed_order", steps=len(res.mode_sequence))
        out["fixed_order"] = {k: getattr(fixed, k) for k in (
            "status", "reason", "steps", "mode_sequence", "phase_durations", "t_f", "effort", "objective", "wall_s")}
    if args.json:
        print(json.dumps(json_safe(out), allow_nan=False))
        return 0 if res.status == "success" else 1
    print(f"switched simplest walker (7.13), {args.indicators} indicators: {res.status}"
          + (f" ({res.reason})" if res.reason else ""))
    print(f"  duration t_f = {res.t_f:.3f} s (Section 7.1.6: ≈ {T_F_THESIS} s); objective {res.objective:.4f} "
          f"(effort {res.effort:.3f} + t_f + switches)")
    print(f"  {res.switches} switches, mode sequence {res.mode_sequence} (1 left foot fixed, 2 right)")
    print(f"  max min(a, 1 − a) = {res.max_fractional_alpha:.1e}, max min(θ, 1 − θ) = {res.max_fractional_theta:.1e}")
    if res.checks:
        c = res.checks
        print(f"  x_h(t_f) = {c['x_h_end_m']:.3f} m; cyclic within {c['cyclicity_max_abs']:.3f}; lowest foot "
              f"{c['min_foot_height_m']:.4f} m; impacts change the energy by ≤ {c['impact_energy_change_max_J']:.3f} J")
    print("   k       γ  intervals  variables  constraints  IPOPT it.  frac α   frac θ    build s  solve s")
    for k, i in enumerate(res.iterations, 1):
        print(f"  {k:2d} {i['gamma']:8.2e} {i['intervals']:9d} {i['nlp_variables']:10d} {i['nlp_constraints']:12d} "
              f"{i['iterations']:9d}  {i['max_fractional_alpha']:7.1e}  {i['max_fractional_theta']:7.1e}  "
              f"{i['build_s']:7.2f}  {i['solve_s']:7.2f}")
    print(f"  wall {res.wall_s:.1f} s")
    if "fixed_order" in out:
        f = out["fixed_order"]
        print(f"  fixed order (Appendix A.2's multi-stage model, {f['steps']} phases): {f['status']}, "
              f"objective {f['objective']:.4f}, t_f {f['t_f']:.3f} s, effort {f['effort']:.3f}")
    return 0 if res.status == "success" else 1


def add_switched_commands(sub: Any) -> None:
    s = sub.add_parser("switched-walker", help="the walk with a free mode sequence (7.13), Section 7.1.6")
    s.add_argument("--indicators", choices=INDICATORS, default="omniscient",
                   help="switching indicators (5.10)/(5.12)/(5.14); the walker's impacts rule out 'involved'")
    s.add_argument("--steps", type=int, default=4, help="stance phases of the kinematic initial guess (4)")
    s.add_argument("--gamma0", type=float, default=WALKER_OPTIONS.gamma0, help="initial VC parameter γ₀ (5e-3)")
    s.add_argument("--rho", type=float, default=WALKER_OPTIONS.rho, help="γ ← ργ (0.5)")
    s.add_argument("--gamma-acc", type=float, default=WALKER_OPTIONS.gamma_acc, help="stop once γ ≤ this (1e-5)")
    s.add_argument("--thesis-relaxation", action="store_true",
                   help="θ with the lower bounds of (5.10) only (ends fractional on this walker)")
    s.add_argument("--compare", action="store_true",
                   help="also solve the fixed-order multi-stage model (Appendix A.2) with the same phases")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_switched_walker)
