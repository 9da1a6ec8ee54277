"""The parametric two-phase gait OCP (7.32) of Section 7.2.2, transcribed by multiple shooting.

The NLP is built once per patient model; the eight virtual bounds b (of which the intervention
parameters p are a subset) are a parameter of the NLP, so a new p never rebuilds a graph.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics.multibody import NB, NQ, NX, STANCE, WalkerDynamics, build_dynamics
from ..model.patient import JOINTS, PatientModel, check_p
from ..transcription.multiple_shooting import JIT_FLAGS, compiled, effort_interval, rk4_interval
from .compiled_cache import jit_scratch, load_or_build, structure_key
from .initial_guess import kinematic_guess
from .layout import Layout
from .physics_checks import check_solution
from .solution import GaitSolution, PhaseTrajectory

# Indices in x = (q, q̇), (7.15) and Table 7.4.
XP, YP, PHI_P, HIP_L, KNEE_L, HIP_R, KNEE_R = range(NQ)
# Indices in the feet vector (x_l, y_l, x_r, y_r, ẋ_l, ẏ_l, ẋ_r, ẏ_r).
FXL, FYL, FXR, FYR, FVXL, FVYL, FVXR, FVYR = range(8)
SWING_Y = (FYL, FYR)
"""Height of the swing foot in phase 1 (left) and phase 2 (right)."""


@dataclass(frozen=True)
class OCPOptions:
    """Transcription and solver settings; defaults follow Section 7.2.4."""

    n_intervals: int = 10
    substeps: int = 4
    """RK4 substeps per interval. 6 keeps every row of Table 7.6 within 4 % (4: 4.06 % at p = 0)
    but then the cold start of the −20 % mass patient fails; see README."""
    tol: float = 1e-6
    max_iter: int = 500
    min_phase_duration: float = 0.05
    max_phase_duration: float = 2.0
    max_wall_s: float = 600.0
    compile: bool = True
    """Compile the phase dynamics to C (cached on disk); False runs CasADi's SX virtual machine."""

    def __post_init__(self) -> None:
        if not isinstance(self.n_intervals, int) or self.n_intervals < 2:
            raise ValueError(f"n_intervals: must be an integer ≥ 2, got {self.n_intervals!r}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps: must be an integer ≥ 1, got {self.substeps!r}")
        if not (self.tol > 0 and math.isfinite(self.tol)):
            raise ValueError(f"tol: must be positive, got {self.tol!r}")
        if not 0 < self.min_phase_duration < self.max_phase_duration:
            raise ValueError("min_phase_duration: must be positive and below max_phase_duration")


class Constraints:
    """g(w) with bounds, each block labelled by the equation it implements."""

    def __init__(self) -> None:
        self.g: list[ca.MX] = []
        self.lb: list[np.ndarray] = []
        self.ub: list[np.ndarray] = []
        self.labels: list[str] = []

    def add(self, label: str, expr: ca.MX, lb: float, ub: float) -> None:
        expr = ca.vec(expr)
        n = expr.numel()
        self.g.append(expr)
        self.lb.append(np.full(n, lb))
        self.ub.append(np.full(n, ub))
        self.labels += [label] * n

    def eq(self, label: str, expr: ca.MX) -> None:
        self.add(label, expr, 0.0, 0.0)

    def geq(self, label: str, expr: ca.MX) -> None:
        self.add(label, expr, 0.0, np.inf)


class GaitOCP:
    """(7.32) for one patient model; ``solve(p)`` for any p of its intervention parameters."""

    def __init__(self, model: PatientModel, options: OCPOptions | None = None) -> None:
        t0 = time.perf_counter()
        self.model = model
        self.options = options or OCPOptions()
        self.dyn: WalkerDynamics = build_dynamics(model)
        self.layout = Layout(self.options.n_intervals)
        with jit_scratch():
            self._build_nlp()
        self.build_s = time.perf_counter() - t0

    # -- transcription ------------------------------------------------------------------------

    def _build_nlp(self) -> None:
        m, o, L = self.model, self.options, self.layout
        N = o.n_intervals
        w = ca.MX.sym("w", L.size)
        b = ca.MX.sym("b", NB)
        X = [L.X(w, j) for j in range(2)]
        U = [L.U(w, j) for j in range(2)]
        H = w[L.h]
        c = Constraints()
        odes = [compiled(ph.ode) if o.compile else ph.ode for ph in self.dyn.phases]
        xs = ca.SX.sym("x", NX)
        swing = [
            ca.Function(f"swing_height_{j}", [xs], [self.dyn.feet(xs)[SWING_Y[j]]]) for j in range(2)
        ]
        self._F = [
            rk4_interval(ode, o.substeps, f"F_{s}", compiled(sw) if o.compile else sw)
            for ode, s, sw in zip(odes, STANCE, swing, strict=True)
        ]
        mu = m.gait.friction
        effort = 0
        for j in range(2):
            ph = self.dyn.phases[j]
            h = H[j] / N
            # (7.32e) dynamics: continuity of the multiple-shooting nodes.
            xf, swing_y = self._F[j].map(N)(X[j][:, :-1], U[j][:, :-1], U[j][:, 1:], h, b)
            c.eq("(7.32e) continuity", xf - X[j][:, 1:])
            lam = ph.ground_reaction.map(N + 1)(X[j], U[j], b)
            tag = ("7.20", "7.21", "7.22") if j == 0 else ("7.24a", "7.24b", "7.24c")
            c.geq(f"({tag[0]}) vertical ground reaction", lam[1, :])
            c.geq(f"({tag[1]}) friction cone", mu * lam[1, :] - lam[0, :])
            c.geq(f"({tag[1]}) friction cone", mu * lam[1, :] + lam[0, :])
            # The swing foot stays above the ground at every RK4 substep, not only at the nodes;
            # the last point is the landing, an equality (7.23a)/(7.25a).
            c.geq(f"({tag[2]}) swing foot above ground", swing_y[:-1])
            effort = effort + ca.sum2(effort_interval(U[j][:, :-1], U[j][:, 1:], h))

        x0, x1m = X[0][:, 0], X[0][:, -1]
        x2p, x2m = X[1][:, 0], X[1][:, -1]
        f0, f1, f2 = self.dyn.feet(x0), self.dyn.feet(x1m), self.dyn.feet(x2m)
        c.eq("(7.17a) both feet on the ground at t=0", ca.vertcat(f0[FYL], f0[FYR]))
        c.eq("(7.17b) right foot at rest at t=0", ca.vertcat(f0[FVXR], f0[FVYR]))
        c.geq("(7.18b) left foot behind right foot", f0[FXR] - f0[FXL])
        eps = math.log(m.gait.eps_pass)
        for i, name in enumerate(JOINTS):
            a = m.joint(name)
            if a.passive:
                qi = x0[[HIP_L, KNEE_L, HIP_R, KNEE_R][i]]
                c.geq("(7.19) initial passive forces below eps_pass", qi - (b[2 * i] - eps / a.c_lower))
                c.geq("(7.19) initial passive forces below eps_pass", (b[2 * i + 1] + eps / a.c_upper) - qi)
        c.eq("(7.23a) left foot lands at T1", f1[FYL])
        c.add("(7.23b) left foot moves down at T1", f1[FVYL], -np.inf, 0.0)
        c.eq("(7.32f) impact map Δ1 at T1", x2p - self.dyn.phases[1].impact(x1m))
        c.eq("(7.25a) right foot lands at T2", f2[FYR])
        c.add("(7.25b) right foot moves down at T2", f2[FVYR], -np.inf, 0.0)
        xend = self.dyn.phases[0].impact(x2m)
        c.add("(7.26) walk forward", x2m[XP], m.gait.x_end, np.inf)
        c.eq("(7.27) cyclic posture", x0[[YP, PHI_P, HIP_L, HIP_R]] - x2m[[YP, PHI_P, HIP_L, HIP_R]])
        pos = [NQ + i for i in (XP, YP, PHI_P, HIP_L, KNEE_L)]
        c.eq("(7.28) cyclic velocities", x0[pos] - xend[pos])

        # (7.31) objective: duration weight · T2 + ∫ Σ u² dt.
        T2 = H[0] + H[1]
        J = m.gait.duration_weight * T2 + effort

        # Simple bounds: (7.29), (7.30), (7.32b), (7.32c), (7.18a).
        lbw = np.full(L.size, -np.inf)
        ubw = np.full(L.size, np.inf)
        xlb = np.array([-np.inf, -np.inf] + [-m.gait.angle_bound] * 5 + [-m.gait.velocity_bound] * 7)
        for j in range(2):
            lbw[L.x[j]] = np.tile(xlb, N + 1)
            ubw[L.x[j]] = np.tile(-xlb, N + 1)
            lbw[L.u[j]] = -1.0
            ubw[L.u[j]] = 1.0
        lbw[L.x[0].start + XP] = ubw[L.x[0].start + XP] = 0.0
        lbw[L.h] = o.min_phase_duration
        ubw[L.h] = o.max_phase_duration
        self.lbw, self.ubw = lbw, ubw
        self.lbg = np.concatenate(c.lb)
        self.ubg = np.concatenate(c.ub)
        self.g_labels = c.labels
        g = ca.vertcat(*c.g)
        self._nlp = {"x": w, "p": b, "f": J, "g": g}
        self._outputs = ca.Function(
            "outputs", [w, b],
            [J, effort, xend,
             ca.horzcat(*[self.dyn.phases[j].ground_reaction.map(N + 1)(X[j], U[j], b) for j in range(2)]),
             ca.horzcat(*[self.dyn.passive.map(N + 1)(X[j], b) for j in range(2)])],
        )
        base = {
            "ipopt.tol": o.tol,
            "ipopt.constr_viol_tol": o.tol,
            "ipopt.max_iter": o.max_iter,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_wall_time": o.max_wall_s,
            "print_time": False,
            "ipopt.linear_solver": "mumps",
        }
        # From the kinematic guess the adaptive barrier update converges more often (it solved
        # the +20 % mass patient where the monotone one did not); monotone is the fallback.
        self._solver_options = {
            "cold": {**base, "ipopt.mu_strategy": "adaptive"},
            "cold_monotone": base,
            # Measured on 1° steps: 6–7 iterations, against 8–13 with mu_init 1e-5/monotone.
            "warm": {
                **base,
                "ipopt.mu_strategy": "adaptive",
                "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": 1e-6,
                "ipopt.warm_start_bound_push": 1e-8,
                "ipopt.warm_start_mult_bound_push": 1e-8,
                "ipopt.warm_start_slack_bound_push": 1e-8,
            },
        }
        self.family = structure_key({"model": self.structure(), "options": {
            "n": N, "m": o.substeps, "tol": o.tol, "max_iter": o.max_iter,
            "h": [o.min_phase_duration, o.max_phase_duration], "wall": o.max_wall_s,
            "jit": JIT_FLAGS if o.compile else None,
        }})
        self._solvers: dict[str, ca.Function] = {}
        for kind in ("cold", "warm"):
            self._solver(kind)

    def _solver_name(self, kind: str) -> str:
        """File name of a solver: its kind and a hash of its IPOPT options."""
        return f"gait_{kind}_{structure_key({'ipopt': self._solver_options[kind]})[:8]}"

    def _solver(self, kind: str) -> ca.Function:
        """The IPOPT solver with option set ``kind``, built (and compiled, cached) on first use."""
        if kind not in self._solvers:
            name, opts = self._solver_name(kind), self._solver_options[kind]

            def build() -> ca.Function:
                return ca.nlpsol(name, "ipopt", self._nlp, opts)

            self._solvers[kind] = load_or_build(self.family, name, build)[0] if self.options.compile else build()
        return self._solvers[kind]

    def structure(self) -> dict[str, object]:
        """What the NLP graph depends on: the model without its virtual bounds and names."""
        d = self.model.to_dict()
        d.pop("name")
        d.pop("parameters")
        for j in d["joints"].values():
            j.pop("lower_deg")
            j.pop("upper_deg")
        return d

    # -- solving ------------------------------------------------------------------------------

    def solve(
        self,
        p: list[float] | tuple[float, ...],
        guess: GaitSolution | np.ndarray,
        warm: bool | None = None,
        kind: str | None = None,
    ) -> GaitSolution:
        """Solve (7.32) at p (rad) from a guess: an earlier solution (warm: primal and dual) or a
        primal vector. ``kind`` picks the IPOPT option set ('cold', 'cold_monotone', 'warm')."""
        check_p(self.model, p)
        b = np.array(self.model.bounds_for(p))
        args: dict[str, object] = {
            "p": b, "lbx": self.lbw, "ubx": self.ubw, "lbg": self.lbg, "ubg": self.ubg,
        }
        if isinstance(guess, GaitSolution):
            if len(guess.w) != self.layout.size:
                raise ValueError(
                    f"guess: {len(guess.w)} variables, this OCP has {self.layout.size} "
                    f"(n_intervals={self.options.n_intervals})"
                )
            args["x0"] = np.asarray(guess.w)
            same = len(guess.lam_g) == len(self.lbg)
            use_warm = same if warm is None else (warm and same)
            if use_warm:
                args["lam_g0"] = np.asarray(guess.lam_g)
                args["lam_x0"] = np.asarray(guess.lam_x)
        else:
            args["x0"] = np.asarray(guess, dtype=float)
            use_warm = False if warm is None else warm
        solver = self._solver(kind or ("warm" if use_warm else "cold"))
        t0 = time.perf_counter()
        try:
            res = solver(**args)
            stats = solver.stats()
        except RuntimeError as e:
            # An evaluation error IPOPT could not recover from: still a result, marked failed.
            nw, ng = self.layout.size, len(self.lbg)
            res = {
                "x": args["x0"],
                "lam_g": args.get("lam_g0", np.zeros(ng)),
                "lam_x": args.get("lam_x0", np.zeros(nw)),
            }
            res["g"] = np.full(ng, np.nan)
            stats = {"return_status": f"solver error: {str(e).splitlines()[-1][:300]}", "success": False}
        wall = time.perf_counter() - t0
        sol = self._solution(p, b, res, stats, wall)
        if np.all(np.isfinite(sol.w)):
            sol.checks = check_solution(self.dyn, sol, self.model.gait.friction, self.options.substeps)
            if sol.success and not sol.checks["all_passed"]:
                failed = [k for k, v in sol.checks.items() if v is False]
                sol.status = "failed"
                sol.reason = f"{sol.reason}, but physical checks failed: {', '.join(failed)}"
        return sol

    def solve_from_guess(self, p: list[float] | tuple[float, ...]) -> GaitSolution:
        """(7.32) at p from the kinematic guess: adaptive barrier first, monotone if that fails."""
        w0 = self.initial_guess(p)
        first = self.solve(p, w0, kind="cold")
        if first.success:
            return first
        second = self.solve(p, w0, kind="cold_monotone")
        if not second.success:
            second.reason = f"{second.reason} (adaptive barrier first: {first.reason})"
        second.iterations += first.iterations
        second.wall_s += first.wall_s
        return second

    def initial_guess(self, p: list[float] | tuple[float, ...]) -> np.ndarray:
        """The kinematic guess at p (no stored solution needed)."""
        check_p(self.model, p)
        odes = (self.dyn.phases[0].ode, self.dyn.phases[1].ode)
        return kinematic_guess(self.model, self.layout, self.model.bounds_for(p), odes)

    def max_violation(self, w: np.ndarray, b: np.ndarray, g: np.ndarray) -> float:
        viol = max(
            float(np.max(np.maximum(self.lbg - g, 0), initial=0)),
            float(np.max(np.maximum(g - self.ubg, 0), initial=0)),
            float(np.max(np.maximum(self.lbw - w, 0), initial=0)),
            float(np.max(np.maximum(w - self.ubw, 0), initial=0)),
        )
        return viol

    def _solution(self, p, b, res, stats, wall) -> GaitSolution:
        L, N = self.layout, self.options.n_intervals
        w = np.array(res["x"]).ravel()
        g = np.array(res["g"]).ravel()
        J, effort, xend, lam, pas = (np.array(v) for v in self._outputs(w, b))
        h = w[L.h]
        T1, T2 = float(h[0]), float(h[0] + h[1])
        viol = self.max_violation(w, b, g) if np.all(np.isfinite(g)) else math.inf
        ipopt_status = str(stats.get("return_status", "unknown"))
        ok = bool(stats.get("success")) and ipopt_status == "Solve_Succeeded"
        reason = ipopt_status
        if ok and viol > self.options.tol:
            ok = False
            reason = f"{ipopt_status}, but constraint violation {viol:.3g} > tol {self.options.tol:g}"
        if not np.all(np.isfinite(w)):
            ok = False
            reason = f"{ipopt_status}; non-finite iterate"
        phases = []
        starts = (0.0, T1)
        for j in range(2):
            t = (starts[j] + np.linspace(0.0, h[j], N + 1)).tolist()
            cols = slice(j * (N + 1), (j + 1) * (N + 1))
            phases.append(
                PhaseTrajectory(
                    t=t,
                    x=L.X(w, j).T.tolist(),
                    u=L.U(w, j).T.tolist(),
                    ground_reaction=lam[:, cols].T.tolist(),
                    passive=pas[:, cols].T.tolist(),
                    stance=STANCE[j],
                )
            )
        sol = GaitSolution(
            status="success" if ok else "failed",
            reason=reason,
            p=[float(v) for v in p],
            parameters=list(self.model.parameters),
            bounds=[float(v) for v in b],
            objective=float(J.item()),
            T1=T1,
            T2=T2,
            effort=float(effort.item()),
            iterations=int(stats.get("iter_count", 0)),
            wall_s=wall,
            max_constraint_violation=viol,
            phases=phases,
            x_end_plus=xend.ravel().tolist(),
            n_intervals=N,
            w=w.tolist(),
            lam_g=np.array(res["lam_g"]).ravel().tolist(),
            lam_x=np.array(res["lam_x"]).ravel().tolist(),
            family=self.family,
        )
        return sol
