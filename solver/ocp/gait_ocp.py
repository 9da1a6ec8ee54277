"""The parametric two-phase gait OCP (7.32) of Section 7.2.2, transcribed by multiple shooting.

The NLP is built once per model topology: every patient constant is an entry of the NLP
parameter θ (``parameters.THETA``), of which the intervention parameters p are a subset, so
neither a new p nor a new patient rebuilds or recompiles a graph.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..dynamics.mirror import is_symmetric, mirrored_ground_reaction, mirrored_impact, mirrored_interval
from ..dynamics.multibody import NTHETA, NX, STANCE, Topology, WalkerDynamics, biorbd_dynamics, build_dynamics
from ..model.parameters import BOUND_NAMES, BY_NAME, SEGMENT_NAMES, THETA, THETA_INDEX
from ..model.patient import PatientModel, check_p
from ..model.state import Q
from ..transcription.multiple_shooting import JIT_FLAGS, Options, Segment, compiled, phase_map, rk4_interval
from .block_derivatives import BlockDerivatives
from .compiled_cache import is_cached, jit_scratch, load_or_build, structure_key
from .gait_constraints import SWING_Y, Constraints, add_gait_constraints, state_bounds, worst_violation
from .initial_guess import VARIANTS, kinematic_guess
from .ipopt_options import NEAR_STEP, ipopt_option_sets
from .layout import Layout
from .options import OCPOptions
from .physics_checks import CheckTolerances, check_solution, dense_integrators
from .solution import GaitSolution, PhaseTrajectory


@dataclass(frozen=True)
class OCPGraph:
    """The NLP's pieces built from one set of dynamics functions (compiled to C or not)."""

    segments: list[list[Segment]]
    """Per phase, its interval functions and how many intervals each carries (the landing last)."""
    grfs: list[ca.Function]
    F: list[ca.Function]
    grf: list[ca.Function]
    node_dyn: WalkerDynamics
    c: Constraints
    J: ca.MX
    effort: ca.MX
    xend: ca.MX


@dataclass(frozen=True)
class PhaseFunctions:
    """What the transcription calls of one phase's dynamics (``multibody.PhaseDynamics``)."""

    ode: ca.Function
    swing_height: ca.Function
    project: ca.Function
    ground_reaction: ca.Function
    impact: ca.Function


class GaitOCP:
    """(7.32) for one patient model; ``solve(p)`` for any p of its intervention parameters."""

    _graphs: dict[bool, OCPGraph]
    """The transcription on plain SX functions (False) and on compiled ones (True), built on first use."""
    _derivs: dict[str, ca.Function] | None
    """IPOPT's block Hessian and Jacobian (``derivatives``), built on first use."""

    def __init__(self, model: PatientModel, options: OCPOptions | None = None) -> None:
        t0 = time.perf_counter()
        self.model = model
        self.options = options or OCPOptions()
        self.topology = Topology.of(model)
        self.mirror = self.options.mirror_phases and self.options.dynamics == "chain" and is_symmetric(self.topology)
        """Whether phase 2's functions are phase 1's through the legs' mirror (``mirror_phases``)."""
        baked = [n for n in model.parameters if BY_NAME[n].path[0] in SEGMENT_NAMES]
        if self.options.dynamics == "biorbd" and baked:
            raise ValueError(f"parameters: {', '.join(baked)} are baked into the biorbd dynamics; use dynamics='chain'")
        self.p_step = tuple(BY_NAME[n].step_internal for n in model.parameters)
        """Each intervention parameter's homotopy step (registry), in solver units."""
        alpha = self.options.contact_stabilisation
        self.dyn: WalkerDynamics = (build_dynamics(self.topology, alpha) if self.options.dynamics == "chain"
                                    else biorbd_dynamics(model, alpha))
        self.layout = Layout(self.options.n_intervals)
        with jit_scratch():
            self._build_nlp()
        self.build_s = time.perf_counter() - t0

    # -- transcription ------------------------------------------------------------------------

    def graph(self, compile: bool) -> OCPGraph:
        """The transcription of (7.32) on the symbols ``self.w_sym``, ``self.theta_sym``; ``compile`` wraps every
        SX function in gcc's JIT (needed only to build a solver: the cached one embeds its binaries)."""
        if compile in self._graphs:
            return self._graphs[compile]
        m, o = self.model, self.options
        N, X, U, H, b = o.n_intervals, self._X, self._U, self._H, self.theta_sym

        def c_(f: ca.Function) -> ca.Function:
            if not compile:
                return f
            with jit_scratch():
                return compiled(f)

        xs, th = ca.SX.sym("x", NX), ca.SX.sym("theta", NTHETA)
        swing = [ca.Function(f"swing_height_{j}", [xs, th], [self.dyn.feet(xs, th)[SWING_Y[j]]], ["x", "theta"],
                             ["height"]) for j in range(2)]
        # The impact maps (7.32f) are compiled too: in the SX virtual machine their Hessians were
        # 15 % of a homotopy's time.
        fns = [PhaseFunctions(c_(ph.ode), c_(sw), c_(ph.project), c_(ph.ground_reaction), c_(ph.impact))
               for ph, sw in zip(self.dyn.phases[:1 if self.mirror else 2], swing, strict=False)]
        landing = o.landing
        segments: list[list[Segment]] = []
        for fn, s in zip(fns, STANCE, strict=False):
            proj = fn.project if o.contact_projection else None
            body = rk4_interval(fn.ode, o.substeps, f"F_{s}", fn.swing_height, proj)
            if landing == o.substeps:
                segments.append([(body, N)])
            else:
                segments.append([(body, N - 1), (rk4_interval(fn.ode, landing, f"F_{s}_landing", fn.swing_height,
                                                              proj), 1)])
        grfs = [fn.ground_reaction for fn in fns]
        impacts = [fn.impact for fn in fns]
        if self.mirror:
            # Phase 2 through the legs' mirror: phase 1's intervals, ground reaction and impact.
            segments.append([(mirrored_interval(F, F.name().replace(*STANCE)), n) for F, n in segments[0]])
            grfs.append(mirrored_ground_reaction(grfs[0], f"grf_{STANCE[1]}"))
            impacts.append(mirrored_impact(impacts[0], f"impact_{STANCE[1]}"))
        F = [phase_map(seg, self._par) for seg in segments]
        grf = [g.map(N + 1, *self._par) for g in grfs]
        ph0, ph1 = (dataclasses.replace(ph, impact=imp) for ph, imp in zip(self.dyn.phases, impacts, strict=True))
        node_dyn = dataclasses.replace(self.dyn, feet=c_(self.dyn.feet), phases=(ph0, ph1))
        c = Constraints()
        J, effort, xend = add_gait_constraints(c, m, node_dyn, F, grf, X, U, H, b, N)
        self._graphs[compile] = OCPGraph(segments, grfs, F, grf, node_dyn, c, J, effort, xend)
        return self._graphs[compile]

    def derivatives(self) -> dict[str, ca.Function]:
        """IPOPT's Hessian and Jacobian from per-interval blocks (block_derivatives.py), of the
        compiled graph, as nlpsol's ``hess_lag`` and ``jac_g`` options; empty without
        ``block_derivatives``. Differentiating the compiled dynamics runs gcc, so compiled they are
        cached on disk beside the solvers: the classical OCP (6.7) assembles its own from them."""
        if not self.options.block_derivatives:
            return {}
        if self._derivs is not None:
            return self._derivs
        gr = self.graph(self.options.compile)
        m, N, X, U, H, b = self.model, self.options.n_intervals, self._X, self._U, self._H, self.theta_sym

        def around(Fs: list[ca.Function], gs: list[ca.Function]) -> tuple[ca.MX, ca.MX]:
            c2 = Constraints()
            J2, _, _ = add_gait_constraints(c2, m, gr.node_dyn, Fs, gs, X, U, H, b, N)
            return J2, ca.vertcat(*c2.g)

        blocks: list[BlockDerivatives] = []

        def block() -> BlockDerivatives:
            if not blocks:
                blocks.append(BlockDerivatives(self.layout, gr.segments, gr.grfs, self._par, self.w_sym, b, X, U, H,
                                               around))
            return blocks[0]

        built = {"hess_lag": lambda: block().hessian(), "jac_g": lambda: block().jacobian()}
        self._derivs = {k: load_or_build(self.family, f"gait_{k}", f)[0] if self.options.compile else f()
                        for k, f in built.items()}
        return self._derivs

    def _build_nlp(self) -> None:
        m, o, L = self.model, self.options, self.layout
        N = o.n_intervals
        self.w_sym = w = ca.MX.sym("w", L.size)
        self.theta_sym = b = ca.MX.sym("theta", NTHETA)
        self._X = X = [L.X(w, j) for j in range(2)]
        self._U = U = [L.U(w, j) for j in range(2)]
        self._H = w[L.h]
        self._par = ("thread", o.threads) if o.threads > 1 else ("serial", 1)
        self._graphs = {}
        self._derivs = None
        plain = self.graph(False)
        c, J, effort, xend = plain.c, plain.J, plain.effort, plain.xend
        self._dense: list[ca.Function] | None = None

        # Simple bounds: (7.29), (7.30), (7.32b), (7.32c), (7.18a).
        lbw = np.full(L.size, -np.inf)
        ubw = np.full(L.size, np.inf)
        xlb, xub = state_bounds(m)
        for j in range(2):
            lbw[L.x[j]] = np.tile(xlb, N + 1)
            ubw[L.x[j]] = np.tile(xub, N + 1)
            lbw[L.u[j]] = -1.0
            ubw[L.u[j]] = 1.0
        lbw[L.x[0].start + Q.XP] = ubw[L.x[0].start + Q.XP] = 0.0
        lbw[L.h] = o.min_phase_duration
        ubw[L.h] = o.max_phase_duration
        self.lbw, self.ubw = lbw, ubw
        self.lbg = np.concatenate(c.lb)
        self.ubg = np.concatenate(c.ub)
        self.g_labels = c.labels
        self._outputs = ca.Function(
            "outputs", [w, b],
            [J, effort, xend,
             ca.horzcat(*[self.dyn.phases[j].ground_reaction.map(N + 1)(X[j], U[j], b) for j in range(2)]),
             ca.horzcat(*[self.dyn.passive.map(N + 1)(X[j], b) for j in range(2)])],
        )
        self.solver_options: dict[str, Options] = ipopt_option_sets(o)
        graph = {
            "n": N, "m": o.substeps, "tol": o.tol, "max_iter": o.max_iter, "warm_max_iter": o.warm_max_iter,
            "h": [o.min_phase_duration, o.max_phase_duration], "wall": o.max_wall_s,
            "jit": JIT_FLAGS if o.compile else None, "block_derivatives": o.block_derivatives,
            "dynamics": o.dynamics, "alpha": o.contact_stabilisation, "projection": o.contact_projection,
        }
        if o.landing != o.substeps:
            graph["m_landing"] = o.landing
        if not self.mirror:
            graph["unmirrored"] = True
        self.family = structure_key({"model": self.structure(), "options": {**graph, "threads": o.threads}})
        # The topology family: solutions of every patient of this graph (warm starts across patients).
        self.topology_family = structure_key({"model": self.structure(), "options": graph})
        # The solution family: everything in the OCP but p — the graph, and every patient constant
        # that is not an intervention parameter. Solutions of one family warm-start each other. The
        # thread count is not in it: threaded and serial maps compute the same NLP bit for bit.
        fixed = {par.name: round(m.value(par.name), 12) for par in (*THETA, BY_NAME["angle_bound"],
                                                                   BY_NAME["velocity_bound"])
                 if par.name not in m.parameters}
        self.solution_family = structure_key({"ocp": self.topology_family, "parameters": list(m.parameters),
                                              "fixed": fixed})
        self.on_solution: Callable[[GaitSolution], None] | None = None
        """Called with every converged solution as soon as it exists (the service stores it)."""
        self._solvers: dict[str, ca.Function] = {}
        self.solves = 0
        """IPOPT solves this object has run, failed ones included."""
        self.ipopt_iterations = 0
        """IPOPT iterations of every solve this object has run, failed ones included (the
        benchmarks' measure of work that does not depend on the host's speed)."""

    def load_solvers(self, *kinds: str) -> None:
        """Load (or build and cache) the IPOPT solvers ``kinds`` now instead of at first use (every
        option set by default), the checks' dense integrators and, with all of them, the
        sensitivities' functions: before processes that share the cache start solving."""
        from .sensitivity import functions  # it builds on this module

        for kind in kinds or tuple(self.solver_options):
            self.nlp_solver(kind)
        self.dense_integrators()
        if not kinds:
            functions(self)

    def solvers_cached(self) -> bool:
        """Whether every IPOPT solver of this OCP, the checks' dense integrators and the
        sensitivities' functions are compiled and on disk (nothing to compile)."""
        from .sensitivity import COMPILED

        return not self.options.compile or all(
            is_cached(self.family, name) for name in
            (*(self._solver_name(kind) for kind in self.solver_options), *self._dense_names(), *COMPILED))

    def _dense_names(self) -> tuple[str, ...]:
        """The compiled dense integrators' names in the cache; none where they run in CasADi's
        virtual machine (``compile`` off, or biorbd's dynamics)."""
        samples = CheckTolerances().samples_per_interval
        return ((f"dense_0_s{samples}", f"dense_1_s{samples}") if self.options.compile
                and self.options.dynamics == "chain" else ())

    def dense_integrators(self) -> list[ca.Function]:
        """The physical checks' fine re-integration of each phase (physics_checks.dense_integrators),
        compiled and cached beside the solvers for the chain's dynamics (an order of magnitude
        faster than CasADi's virtual machine, the same numbers), built on first use."""
        if self._dense is None:
            o = self.options
            plain = dense_integrators(self.dyn, [ph.ode for ph in self.dyn.phases], o.n_intervals, o.substeps,
                                      CheckTolerances().samples_per_interval)
            names = self._dense_names()
            self._dense = [load_or_build(self.family, name, functools.partial(compiled, f))[0]
                           for name, f in zip(names, plain, strict=True)] if names else plain
        return self._dense

    def _solver_name(self, kind: str) -> str:
        """File name of a solver: its kind and a hash of its IPOPT options."""
        return f"gait_{kind}_{structure_key({'ipopt': self.solver_options[kind]})[:8]}"

    def nlp_solver(self, kind: str) -> ca.Function:
        """The IPOPT solver with option set ``kind``, built (and compiled, cached) on first use."""
        if kind not in self._solvers:
            name, opts = self._solver_name(kind), self.solver_options[kind]

            def build() -> ca.Function:
                gr = self.graph(self.options.compile)
                nlp = {"x": self.w_sym, "p": self.theta_sym, "f": gr.J, "g": ca.vertcat(*gr.c.g)}
                return ca.nlpsol(name, "ipopt", nlp, {**opts, **self.derivatives()})

            self._solvers[kind] = load_or_build(self.family, name, build)[0] if self.options.compile else build()
        return self._solvers[kind]

    def structure(self) -> dict[str, object]:
        """What the NLP graph depends on beyond θ: the topology (and, for the biorbd dynamics,
        the segments baked into it)."""
        out: dict[str, object] = {"topology": list(self.topology.passive), "theta": [p.name for p in THETA]}
        if self.options.dynamics == "biorbd":
            out["segments"] = self.model.to_dict()["segments"]
        return out

    # -- solving ------------------------------------------------------------------------------

    def check_p(self, p: list[float] | tuple[float, ...], field_name: str = "p") -> None:
        """ValueError naming ``field_name`` unless p is a valid value of the intervention parameters."""
        check_p(self.model, p, field_name)

    def solve(
        self,
        p: list[float] | tuple[float, ...],
        guess: GaitSolution | np.ndarray,
        warm: bool | None = None,
        kind: str | None = None,
        theta: np.ndarray | None = None,
    ) -> GaitSolution:
        """Solve (7.32) at p (rad) from a guess: an earlier solution (warm: primal and dual) or a
        primal vector. ``kind`` picks the IPOPT option set (``ipopt_option_sets``); by default warm
        starts within NEAR_STEP use 'warm_near', those with ``theta`` 'warm_patient'. ``theta``: another
        patient vector of this topology (a step of the homotopy between patients); its solution
        belongs to no patient's family and is not passed to ``on_solution``."""
        check_p(self.model, p)
        b = self.model.theta_for(p) if theta is None else np.asarray(theta, dtype=float)
        if b.shape != (NTHETA,):
            raise ValueError(f"theta: expected {NTHETA} values, got {b.shape}")
        args: dict[str, np.ndarray] = {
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
        if kind is None and theta is not None:
            kind = "warm_patient" if use_warm else "cold"
        if kind is None:
            near = use_warm and isinstance(guess, GaitSolution) and len(guess.p) == len(p) and max(
                abs(a - c) / s for a, c, s in zip(p, guess.p, self.p_step, strict=True)) <= NEAR_STEP + 1e-12
            kind = ("warm_near" if near else "warm") if use_warm else "cold"
        solver = self.nlp_solver(kind)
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
        self.ipopt_iterations += int(stats.get("iter_count", 0))
        self.solves += 1
        sol = self._solution(p, b, res, stats, wall)
        if np.all(np.isfinite(sol.w)):
            sol.checks = self.physical_checks(sol)
            if sol.success and not sol.checks["all_passed"]:
                failed = [k for k, v in sol.checks.items() if v is False and k != "all_passed"]
                sol.status = "failed"
                sol.reason = f"{sol.reason}, but physical checks failed: {', '.join(failed)}"
        sol.start = "warm start" if isinstance(guess, GaitSolution) else "kinematic guess"
        if theta is not None:
            sol.family, sol.start = "", "patient homotopy"
        elif sol.success and self.on_solution is not None:
            self.on_solution(sol)
        return sol

    def physical_checks(self, sol: GaitSolution) -> dict[str, object]:
        """physics_checks.check_solution of a solution of this OCP (its θ's friction, the compiled
        dense integrators)."""
        return check_solution(self.dyn, sol, float(sol.theta[THETA_INDEX["friction"]]), self.options.substeps,
                              integrators=self.dense_integrators())

    def solve_past_fold(self, p: list[float] | tuple[float, ...], guess: GaitSolution) -> GaitSolution:
        """(7.32) at p from a converged neighbour whose branch ends before p (a homotopy's last
        resort): the adaptive barrier and the full iteration budget from its primal and dual
        point; if that finds no gait that passes the checks, the branch a cold start at p finds
        (``solve_from_guess``), with ``start`` saying so."""
        sol = self.solve(p, guess, kind="cold")
        if sol.success:
            return sol
        cold = self.solve_from_guess(p)
        cold.iterations += sol.iterations
        cold.wall_s += sol.wall_s
        cold.start = f"kinematic guess at the fold (from the last gait: {sol.reason})"[:500]
        return cold

    def solve_from_guess(self, p: list[float] | tuple[float, ...]) -> GaitSolution:
        """(7.32) at p from the kinematic guess: adaptive barrier first, monotone if that fails;
        then the other guesses of ``initial_guess.VARIANTS`` until one converges to a gait that
        passes every physical check. Iterations and wall time are the attempts' sum."""
        tried: list[GaitSolution] = []
        for k, (dur, lift) in enumerate(VARIANTS):
            w0 = self.initial_guess(p, dur, lift)
            for kind in ("cold", "cold_monotone") if k == 0 else ("cold",):
                sol = self.solve(p, w0, kind=kind)
                tried.append(sol)
                if sol.success:
                    break
            if sol.success:
                break
        sol.iterations = sum(t.iterations for t in tried)
        sol.wall_s = sum(t.wall_s for t in tried)
        if len(tried) > 1:
            earlier = "; ".join(t.reason for t in tried[:-1])
            sol.start = f"kinematic guess (attempt {len(tried)}; before: {earlier})"[:500]
            if not sol.success:
                sol.reason = f"{sol.reason} (earlier attempts: {earlier})"
        return sol

    def initial_guess(self, p: list[float] | tuple[float, ...], duration_scale: float = 1.0,
                      lift_scale: float = 1.0) -> np.ndarray:
        """The kinematic guess at p (no stored solution needed)."""
        check_p(self.model, p)
        odes = (self.dyn.phases[0].ode, self.dyn.phases[1].ode)
        return kinematic_guess(self.model.with_p(p), self.layout, odes, duration_scale, lift_scale)

    def worst_violation(self, w: np.ndarray, g: np.ndarray) -> tuple[str, float]:
        """The equation (its label) whose constraint or bound is violated most at (w, g), and by how much."""
        return worst_violation(self.g_labels, g, self.lbg, self.ubg, w, self.lbw, self.ubw)

    def infeasibility(self, w: Sequence[float], p: Sequence[float]) -> float:
        """How far a primal start w lies from (7.32)'s constraints at p: the largest violation of
        any constraint or bound (inf where an evaluation is not finite)."""
        from .sensitivity import functions  # it builds on this module; its g is the solver's own

        b = self.model.theta_for(tuple(p))
        try:
            g = np.asarray(functions(self).g(ca.DM(list(w)), ca.DM(b))).ravel()
        except RuntimeError:  # an evaluation CasADi could not complete, as in solve()
            return math.inf
        v = self.worst_violation(np.asarray(w, dtype=float), g)[1] if np.all(np.isfinite(g)) else math.inf
        return v if math.isfinite(v) else math.inf

    def solution_from(self, p: tuple[float, ...], theta: np.ndarray, res: dict[str, Any]) -> GaitSolution:
        """The GaitSolution of a point IPOPT did not return (``res``: x, g, lam_g, lam_x), e.g. the
        linearised solution of ocp/sensitivity.py; marked not solved."""
        return self._solution(p, theta, res, {"return_status": "not solved", "success": False}, 0.0)

    def _solution(self, p: Sequence[float], b: np.ndarray, res: Mapping[str, Any], stats: Mapping[str, Any],
                  wall: float) -> GaitSolution:
        L, N = self.layout, self.options.n_intervals
        w = np.array(res["x"]).ravel()
        g = np.array(res["g"]).ravel()
        J, effort, xend, lam, pas = (np.array(v) for v in self._outputs(w, b))
        h = w[L.h]
        T1, T2 = float(h[0]), float(h[0] + h[1])
        where, viol = self.worst_violation(w, g) if np.all(np.isfinite(g)) else ("", math.inf)
        ipopt_status = str(stats.get("return_status", "unknown"))
        ok = bool(stats.get("success")) and ipopt_status == "Solve_Succeeded"
        reason = ipopt_status
        if not ok and math.isfinite(viol) and viol > self.options.tol:
            reason = f"{ipopt_status} (largest constraint violation {viol:.3g}, in {where})"
        if ok and viol > self.options.tol:
            ok = False
            reason = f"{ipopt_status}, but constraint violation {viol:.3g} > tol {self.options.tol:g} in {where}"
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
            bounds=[float(b[THETA_INDEX[n]]) for n in BOUND_NAMES],
            theta=[float(v) for v in b],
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
            family=self.solution_family,
            topology=self.topology_family,
        )
        return sol
