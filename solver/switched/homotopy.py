"""The homotopy γ ← ργ (5.22) coupled to grid refinement (7.14), Sections 5.7 and 7.1.5."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..summaries import Progress
from ..transcription.radau import interpolate, radau_points
from .nlp import SwitchedNLP, initial_indicators
from .problem import Discretisation, HomotopyOptions, Iteration, SwitchedProblem, SwitchedResult, frac


def marked_intervals(s: Discretisation, theta: np.ndarray, gamma: float) -> np.ndarray:
    """(7.14): at an inner point t_i, ‖θ^{i−1}‖∞ > ε₁ = γ/10 (a switch or fractional modes nearby)
    or a control jump ‖U^{(i−1)}(t_i) − U^{(i)}(t_i)‖∞ > ε₂ = 10γ marks both adjacent intervals."""
    N = len(s.h)
    marked = np.zeros(N, dtype=bool)
    for i in range(1, N):
        if np.max(np.abs(theta[i - 1])) > gamma / 10 or np.max(np.abs(s.U[i - 1][1] - s.U[i][0])) > 10 * gamma:
            marked[i - 1] = marked[i] = True
    return marked


def bisect(s: Discretisation, marked: np.ndarray, degree: int) -> Discretisation:
    """Bisect the marked intervals; states, Lagrange state and controls by interpolation, modes kept
    (Section 7.1.5's warm start)."""
    tau = np.array(radau_points(degree))
    h, X, Z, U, A = [], [], [], [], []
    for i in range(len(s.h)):
        if not marked[i]:
            h.append(s.h[i])
            X.append(s.X[i])
            Z.append(s.Z[i])
            U.append(s.U[i])
            A.append(s.A[i])
            continue
        for lo in (0.0, 0.5):
            pts = [lo, *(lo + 0.5 * tau)]
            h.append(s.h[i] / 2)
            X.append(np.array([interpolate(degree, s.X[i], p) for p in pts]))
            Z.append(np.array([interpolate(degree, s.Z[i][:, None], p)[0] for p in pts]))
            U.append(np.array([s.U[i][0] + (s.U[i][1] - s.U[i][0]) * q for q in (lo, lo + 0.5)]))
            A.append(s.A[i])
    return Discretisation(np.array(h), np.array(X), np.array(Z), np.array(U), np.array(A), s.T)


def planned_iterations(opts: HomotopyOptions) -> int:
    """The number of NLPs from γ₀ to the first γ ≤ γ_acc without infeasible ones: 10 in 7.1.6."""
    return 1 + math.ceil(math.log(opts.gamma_acc / opts.gamma0) / math.log(opts.rho) - 1e-12)


def solve_switched(prob: SwitchedProblem, guess: Discretisation, opts: HomotopyOptions | None = None,
                   progress: Progress | None = None) -> tuple[SwitchedResult, Discretisation]:
    """Section 5.7: solve, refine, γ ← ργ, until an NLP with γ ≤ γ_acc is solved.

    Before the first NLP the guess's own mode sequence is held fixed once, so that the states
    become dynamically consistent before the modes are freed.
    """
    opts = opts or HomotopyOptions()
    t0 = time.perf_counter()
    say = progress or (lambda _: None)
    nlp = SwitchedNLP(prob, guess.h, opts)
    th0, be0 = initial_indicators(prob, guess.A, nlp.n_theta)
    lbw, ubw = nlp.fixed_modes(guess, th0)
    res = nlp.solver(x0=nlp.pack(guess, th0, be0), p=opts.gamma0, lbx=lbw, ubx=ubw, lbg=nlp.lbg, ubg=nlp.ubg)
    st = nlp.solver.stats()
    say({"stage": "switched", "iteration": 0, "gamma": opts.gamma0,
         "message": f"fixed-sequence warm-up: {st['return_status']} in {st['iter_count']} iterations"})
    x0 = np.asarray(res["x"]).ravel() if st["success"] else nlp.pack(guess, th0, be0)
    its: list[Iteration] = []
    last: tuple[SwitchedNLP, np.ndarray] | None = None
    gamma, infeasible = opts.gamma0, 0
    while True:
        st, w, f = _solve(nlp, x0, gamma)
        s_new, th, _ = nlp.unpack(w)
        ok = bool(st["success"])
        marked = marked_intervals(s_new, th, gamma)
        its.append(Iteration(gamma=gamma, intervals=nlp.N, nlp_variables=w.size, nlp_constraints=nlp.lbg.size,
                             status=st["return_status"], iterations=int(st["iter_count"]), objective=f,
                             max_fractional_alpha=frac(s_new.A), max_fractional_theta=frac(th),
                             refined=int(marked.sum()) if ok else 0, build_s=nlp.build_s, solve_s=st["wall_s"],
                             retried_after=st.get("retried_after", "")))
        say({"stage": "switched", "iteration": len(its), "of": planned_iterations(opts), "gamma": gamma,
             "message": f"γ = {gamma:.2e}: {st['return_status']} in {st['iter_count']} iterations, "
                        f"{nlp.N} intervals, fractional α {frac(s_new.A):.1e}, θ {frac(th):.1e}"})
        if not ok:
            if st["return_status"] == "Infeasible_Problem_Detected" and infeasible < opts.max_infeasible_refinements:
                infeasible += 1  # Section 5.7: refine and try the same γ again
                s_ref = bisect(s_new, marked if marked.any() else np.ones(nlp.N, dtype=bool), opts.degree)
                nlp, x0 = _next(prob, s_ref, opts)
                continue
            reason = f"NLP at γ = {gamma:.2e} on {nlp.N} intervals failed: {st['return_status']}"
            return _result("failed", reason, last, its, t0), _final(last, s_new)
        last, infeasible = (nlp, w), 0
        if gamma <= opts.gamma_acc:
            break
        if nlp.N + int(marked.sum()) > opts.max_intervals:
            reason = f"the refined grid would exceed max_intervals = {opts.max_intervals} at γ = {gamma:.2e}"
            return _result("failed", reason, last, its, t0), _final(last, s_new)
        if marked.any():
            nlp, x0 = _next(prob, bisect(s_new, marked, opts.degree), opts)
        else:
            x0 = w  # same grid: the whole primal vector, θ and β included
        gamma *= opts.rho  # (5.22)
    return _result("success", "", last, its, t0), _final(last, s_new)


def _final(last: tuple[SwitchedNLP, np.ndarray] | None, fallback: Discretisation) -> Discretisation:
    """The iterate the result describes: the last solved NLP's, else the last attempt's."""
    return last[0].unpack(last[1])[0] if last else fallback


def _solve(nlp: SwitchedNLP, x0: np.ndarray, gamma: float) -> tuple[dict[str, Any], np.ndarray, float]:
    """IPOPT from x0; a failure other than infeasibility is retried once with the monotone barrier."""
    t = time.perf_counter()
    args: dict[str, np.ndarray | float] = {"x0": x0, "p": gamma, "lbx": nlp.lbw, "ubx": nlp.ubw,
                                           "lbg": nlp.lbg, "ubg": nlp.ubg}
    res = nlp.solver(**args)
    st = dict(nlp.solver.stats())
    if not st["success"] and st["return_status"] != "Infeasible_Problem_Detected":
        first = st["return_status"]
        res = nlp.monotone(**args)
        st = {**nlp.monotone.stats(), "retried_after": first}
    return {**st, "wall_s": time.perf_counter() - t}, np.asarray(res["x"]).ravel(), float(res["f"])


def _next(prob: SwitchedProblem, s: Discretisation, opts: HomotopyOptions) -> tuple[SwitchedNLP, np.ndarray]:
    nlp = SwitchedNLP(prob, s.h, opts)
    th, be = initial_indicators(prob, s.A, nlp.n_theta)  # θ^i = min(α_j1(t_i), α_j2(t_{i+1})), Section 7.1.5
    return nlp, nlp.pack(s, th, be)


def _result(status: str, reason: str, last: tuple[SwitchedNLP, np.ndarray] | None, its: list[Iteration],
            t0: float) -> SwitchedResult:
    wall = time.perf_counter() - t0
    if last is None:
        return SwitchedResult(status, reason, math.nan, math.nan, math.nan, 0, [], math.nan, math.nan, its, wall_s=wall)
    nlp, w = last
    s, th, _ = nlp.unpack(w)
    modes = [int(np.argmax(a)) + 1 for a in s.A]
    seq = [modes[0]] + [m for k, m in enumerate(modes[1:]) if m != modes[k]]
    fa, ft = frac(s.A), frac(th)
    if status == "success" and max(fa, ft) > 1e-3:
        status = "fractional"
        reason = f"the modes are not binary at the end: max min(a, 1 − a) = {fa:.2e}, for θ {ft:.2e}"
    ok = [i for i in its if i["status"] == "Solve_Succeeded"]
    return SwitchedResult(
        status=status, reason=reason, t_f=s.T, objective=ok[-1]["objective"] if ok else math.nan,
        effort=float(s.Z[-1][-1]), switches=len(seq) - 1, mode_sequence=seq,
        max_fractional_alpha=fa, max_fractional_theta=ft, iterations=its,
        grid=np.concatenate([[0.0], np.cumsum(s.h)]).tolist(), modes=modes,
        theta=th.tolist(), alpha=s.A.tolist(),
        states=[x[0].tolist() for x in s.X[:1]] + [x[-1].tolist() for x in s.X],
        states_after=[x[0].tolist() for x in s.X] + [s.X[-1][-1].tolist()],
        controls=[u[0].tolist() for u in s.U] + [s.U[-1][1].tolist()], wall_s=wall,
    )
