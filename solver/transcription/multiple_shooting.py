"""Direct multiple shooting (Section 2.4.1) for a phase of free duration.

On each of the N shooting intervals the control is linear between its two nodes (piecewise
linear, stage-wise continuous controls, Section 7.2.4) and the state is carried by RK4 with M
substeps. The interval map is an MX function calling the phase's right-hand side, an SX
function that can be compiled to C (with all the derivatives CasADi asks of it); the interval
map is ``map``-ped over the intervals, so the compiler only ever sees that one small function.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TypeAlias

import casadi as ca

OptionValue: TypeAlias = (
    "bool | int | float | str | ca.Function | Sequence[OptionValue] | Mapping[str, OptionValue] | None"
)
"""A value of a CasADi or plugin (IPOPT) option, as CasADi's stub types it."""
Options: TypeAlias = dict[str, OptionValue]
"""Options of a CasADi Function or solver (``ca.Function``, ``ca.nlpsol``)."""

JIT_FLAGS = ["-O1", "-march=native", "-ffp-contract=off"]
"""-O1 -march=native: about the time per IPOPT iteration of -O2 for half its compile time, and
faster than -O1 alone or -O0 (docs/speed.md). Binaries are cached per CPU (compiled_cache).
-ffp-contract=off: no fused multiply-adds, so compiled code rounds exactly as CasADi's SX virtual
machine does, and a derivative does not change in its last bits with the number of directions
it is compiled for (with contraction, the block Jacobian of block_derivatives.py did, and the
thesis patient's cold solve went to another local minimum, φ 0.543 after 203 iterations)."""


JIT_DIRECTORY = "/proc/self/cwd/" if Path("/proc/self/cwd").is_dir() else ""
"""Where gcc's objects go, and where a loaded Function writes its embedded binary back before it
opens it. CasADi records this directory in the serialized Function, made absolute: with the
default (the working directory at compile time) every process that loads a cached solver writes
its binaries to the same files, and one that loads while another runs truncates the other's
mapped library (a bus error, seen when two workers started together). ``/proc/self/cwd`` is
each process's own working directory, a private scratch one (``compiled_cache.jit_scratch``),
which the process removes as it exits; CasADi's own clean-up would resolve the path later,
against another directory, so it is off."""


def compiled(f: ca.Function, name: str | None = None) -> ca.Function:
    """``f`` (SX, or MX over SX functions) just-in-time compiled with gcc; derivatives inherit the
    option and are compiled as CasADi requests them, and serialization embeds the binaries."""
    opts: Options = {
        "jit": True,
        "compiler": "shell",
        "jit_options": {"flags": JIT_FLAGS, "verbose": False, "directory": JIT_DIRECTORY, "cleanup": False},
        "jit_serialize": "embed",
        "jit_cleanup": False,
    }
    label = name or f"{f.name()}_c"
    if f.is_a("SXFunction"):
        sx = f.sx_in()
        return ca.Function(label, sx, f.call(sx), f.name_in(), f.name_out(), opts)
    mx = f.mx_in()
    return ca.Function(label, mx, f.call(mx), f.name_in(), f.name_out(), opts)


def rk4_interval(
    ode: ca.Function, substeps: int, name: str = "F", observe: ca.Function | None = None,
    project: ca.Function | None = None,
) -> ca.Function:
    """(x0, u0, u1, h, b) → (x(h), [observe(x, b) at the M substep ends]) for ẋ = ode(x, u(t), b),
    u linear from u0 to u1 on [0, h]. The observations let path constraints hold between the
    shooting nodes too, not only at them. ``project(x, b)``, if given, maps x(h) back onto the
    DAE's invariant (the stance foot's contact)."""
    if substeps < 1:
        raise ValueError(f"substeps: must be at least 1, got {substeps}")
    nx, nu, nb = ode.size1_in(0), ode.size1_in(1), ode.size1_in(2)
    x0 = ca.MX.sym("x0", nx)
    u0 = ca.MX.sym("u0", nu)
    u1 = ca.MX.sym("u1", nu)
    h = ca.MX.sym("h")
    b = ca.MX.sym("b", nb)
    dt = h / substeps
    x = x0
    seen = []
    for k in range(substeps):
        s0, sm, s1 = k / substeps, (k + 0.5) / substeps, (k + 1) / substeps
        ua, um, ub = u0 + (u1 - u0) * s0, u0 + (u1 - u0) * sm, u0 + (u1 - u0) * s1
        k1 = ode(x, ua, b)
        k2 = ode(x + dt / 2 * k1, um, b)
        k3 = ode(x + dt / 2 * k2, um, b)
        k4 = ode(x + dt * k3, ub, b)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if observe is not None:
            seen.append(observe(x, b))
    if project is not None:
        x = project(x, b)
    obs = ca.horzcat(*seen) if seen else ca.MX(0, substeps)
    return ca.Function(name, [x0, u0, u1, h, b], [x, obs], ["x0", "u0", "u1", "h", "b"], ["xf", "obs"])


Segment: TypeAlias = "tuple[ca.Function, int]"
"""A shooting interval function and how many consecutive intervals of a phase it carries."""


def phase_map(segments: list[Segment], par: tuple[str, int]) -> ca.Function:
    """(X0, U0, U1, h, b) → (x(h), observations) over a phase's intervals, column k for interval
    k, each run of intervals by its own interval function mapped over the run (``par``: CasADi's
    map parallelisation); a single segment is that function's map. Observations are concatenated
    interval after interval."""
    if len(segments) == 1:
        f, n = segments[0]
        return f.map(n, *par)
    f0 = segments[0][0]
    n = sum(k for _, k in segments)
    nx, nu, nb = f0.size1_in(0), f0.size1_in(1), f0.size1_in(4)
    X0, U0, U1 = ca.MX.sym("x0", nx, n), ca.MX.sym("u0", nu, n), ca.MX.sym("u1", nu, n)
    h, b = ca.MX.sym("h"), ca.MX.sym("b", nb)
    xs, obs, k0 = [], [], 0
    for f, k in segments:
        cols = slice(k0, k0 + k)
        xf, ob = f.map(k, *par)(X0[:, cols], U0[:, cols], U1[:, cols], h, b)
        xs.append(xf)
        obs.append(ob)
        k0 += k
    return ca.Function("phase_map", [X0, U0, U1, h, b], [ca.horzcat(*xs), ca.horzcat(*obs)],
                       ["x0", "u0", "u1", "h", "b"], ["xf", "obs"])


def effort_interval(u0: ca.MX, u1: ca.MX, h: ca.MX) -> ca.MX:
    """∫₀ʰ Σᵢ uᵢ(t)² dt for u linear from u0 to u1: exact, h/3 Σ(u0² + u0·u1 + u1²) (7.31)."""
    return h / 3 * ca.sum1(u0**2 + u0 * u1 + u1**2)
