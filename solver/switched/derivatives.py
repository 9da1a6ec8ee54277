"""IPOPT's Jacobian and Lagrangian Hessian of the switched collocation NLP, from its blocks.

Every constraint but the few boundary rows belongs to one interval or one grid point, and each of
those depends only on its own ≈ 50 variables. Each block is differentiated symbolically once per
problem (SX) and mapped over the grid; the results are placed into the NLP's sparse matrices.
CasADi's own derivatives of the mapped NLP colour the whole Hessian instead (about four times
the time per iteration), and expanding the whole NLP to SX costs more to build than to solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..ocp.block_derivatives import assemble_blocks, block_places


@dataclass(frozen=True)
class Block:
    """The derivatives of one block ``f(z, params) → (g, cost)``, z its stacked variable inputs."""

    hess: ca.Function
    """(z, params…, λ, σ) → ∇²_z (λᵀ g + σ·weight·cost), full."""
    jac: ca.Function
    """(z, params…) → (g, ∂g/∂z)."""


@dataclass(frozen=True)
class Placed:
    """A block mapped over K places of the NLP."""

    block: Block
    z: ca.MX
    """nz × K: the variables of each place."""
    params: list[ca.MX | ca.DM]
    rows: np.ndarray
    """K × m: each place's rows of g."""
    cols: np.ndarray
    """K × nz: each place's columns of w (the order of z)."""


def block(f: ca.Function, variables: list[int], cost_weight: float) -> Block:
    """Differentiate ``f`` (outputs g, cost) in the inputs ``variables``; the others are parameters."""
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    sizes = [ins[i].numel() for i in variables]
    z = ca.SX.sym("z", sum(sizes))
    parts = ca.vertsplit(z, np.cumsum([0, *sizes]).tolist())
    args = list(ins)
    for i, p in zip(variables, parts, strict=True):
        args[i] = ca.reshape(p, ins[i].shape)
    params = [ins[i] for i in range(f.n_in()) if i not in variables]
    g, cost = f(*args)
    lam, sigma = ca.SX.sym("lam", g.numel()), ca.SX.sym("sigma")
    lagrangian = ca.dot(lam, g) + sigma * cost_weight * cost
    H = ca.hessian(lagrangian, z)[0]
    hess = ca.Function(f"hess_{f.name()}", [z, *params, lam, sigma], [H])
    jac = ca.Function(f"jac_{f.name()}", [z, *params], [g, ca.jacobian(g, z)])
    return Block(hess, jac)


def hessian(n: int, w: ca.MX, p: ca.MX, places: list[Placed], rest_lagrangian: tuple[ca.MX, ca.MX, ca.MX]
            ) -> ca.Function:
    """nlp_hess_l: triu of the placed blocks' Hessians plus the rest's; ``rest_lagrangian`` is
    (λ_rest, σ, λ_restᵀ g_rest + σ·(the objective outside the blocks)) on w."""
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", sum(pl.rows.size for pl in places) + rest_lagrangian[0].numel())
    lam_rest, sigma, term = rest_lagrangian
    n_blocks = lam_g.numel() - lam_rest.numel()
    h_rest = ca.triu(ca.hessian(term, w)[0])
    rest = ca.Function("hess_rest", [w, p, lam_rest, sigma], [h_rest])(w, p, lam_g[n_blocks:], lam_f)
    values, entries = [rest], []
    r, c = (np.array(v, dtype=int) for v in rest.sparsity().get_triplet())
    entries.append((r, c, np.arange(len(r)), np.ones(len(r))))
    for pl in places:
        K = pl.rows.shape[0]
        lam = ca.reshape(lam_g[pl.rows.ravel().tolist()], pl.rows.shape[1], K)
        hv = pl.block.hess.map(K, "serial")(pl.z, *pl.params, lam, lam_f)
        r, c = block_places(hv.sparsity(), pl.cols, pl.cols)
        keep = np.flatnonzero(r <= c)  # the blocks are full and symmetric: one triangle of each pair
        values.append(hv)
        entries.append((r[keep], c[keep], keep, np.ones(len(keep))))
    return ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [assemble_blocks((n, n), values, entries)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


def jacobian(n: int, w: ca.MX, p: ca.MX, places: list[Placed], g_rest: ca.MX) -> ca.Function:
    """nlp_jac_g for g = (the places' g in order, then ``g_rest``)."""
    gs, values, entries = [], [], []
    row0 = 0
    for pl in places:
        gv, jv = pl.block.jac.map(pl.rows.shape[0], "serial")(pl.z, *pl.params)
        gs.append(ca.vec(gv))
        r, c = block_places(jv.sparsity(), pl.rows, pl.cols)
        values.append(jv)
        entries.append((r, c, np.arange(len(r)), np.ones(len(r))))
        row0 += pl.rows.size
    j_rest = ca.jacobian(g_rest, w)
    r, c = (np.array(v, dtype=int) for v in j_rest.sparsity().get_triplet())
    values.append(j_rest)
    entries.append((r + row0, c, np.arange(len(r)), np.ones(len(r))))
    g = ca.vertcat(*gs, g_rest)
    jac = assemble_blocks((g.numel(), n), values, entries)
    return ca.Function("nlp_jac_g", [w, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])
