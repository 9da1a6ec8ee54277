"""The Hessian of the Lagrangian of (7.32), assembled from per-interval and per-node blocks.

CasADi's own Hessian of the NLP colours the whole 398 × 398 matrix; because consecutive shooting
intervals share a control node (piecewise linear controls), that needs 27 directions in every
interval. Here each interval's Hessian is taken on its own 23 variables (x_k, u_k, u_{k+1}, T_j)
and each node's ground reaction on its 18, then summed into the NLP's upper triangle: the same
matrix, with fewer directions through the dynamics' second derivatives (the bulk of an iteration).
The interval and node maps enter the constraints only linearly (continuity (7.32e), (7.20)–(7.25)),
so the rest of the Lagrangian is differentiated with their outputs held as free symbols.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from ..dynamics.multibody import NU, NX
from .layout import Layout

BuildConstraints = Callable[[list, list], tuple[ca.MX, ca.MX]]
"""(interval maps, node maps) → (objective, g): the constraints built around the given maps."""


def _block_hessian(f: ca.Function, sizes: list[int], scale_last: float | None, name: str) -> ca.Function:
    """(z, b, ȳ...) → the Hessian of Σ ȳᵢᵀ fᵢ(z) on z = vertcat(inputs), upper triangle. With
    ``scale_last`` the last input enters f divided by it (the interval length h = T_j/N)."""
    z = ca.MX.sym("z", sum(sizes))
    b = ca.MX.sym("b", f.size1_in(f.n_in() - 1))
    parts = ca.vertsplit(z, np.cumsum([0, *sizes]).tolist())
    if scale_last is not None:
        parts[-1] = parts[-1] / scale_last
    outs = f(*parts, b)
    outs = outs if isinstance(outs, tuple) else (outs,)
    ybar = [ca.MX.sym(f"y{i}", o.numel()) for i, o in enumerate(outs)]
    lag = sum(ca.dot(y, ca.vec(o)) for y, o in zip(ybar, outs, strict=True))
    hess = ca.triu(ca.hessian(lag, z)[0])
    return ca.Function(name, [z, b, *ybar], [hess])


class BlockHessian:
    """Builds ``nlp_hess_l`` for IPOPT: (w, b, λ_f, λ_g) → triu ∇²_w (λ_f J + λ_gᵀ g)."""

    def __init__(
        self,
        layout: Layout,
        intervals: list[ca.Function],
        grfs: list[ca.Function],
        par: tuple[str, int],
    ) -> None:
        self.layout, self.N = layout, layout.n
        N = self.N
        self._hf = [_block_hessian(F, [NX, NU, NU, 1], N, f"hess_{F.name()}").map(N, *par) for F in intervals]
        self._hg = [_block_hessian(g, [NX, NU], None, f"hess_{g.name()}").map(N + 1, *par) for g in grfs]
        self._obs = [F.size_out(1) for F in intervals]

    def function(self, w: ca.MX, b: ca.MX, X: list[ca.MX], U: list[ca.MX], H: ca.MX,
                 build: BuildConstraints) -> ca.Function:
        L, N = self.layout, self.N
        lam_f = ca.MX.sym("lam_f")
        # The constraints with every map output a free symbol: g is linear in those.
        yx = [ca.MX.sym(f"yx{j}", NX, N) for j in range(2)]
        yo = [ca.MX.sym(f"yo{j}", self._obs[j][0], self._obs[j][1] * N) for j in range(2)]
        yg = [ca.MX.sym(f"yg{j}", 2, N + 1) for j in range(2)]
        fake_F = [lambda *a, j=j: (yx[j], yo[j]) for j in range(2)]
        fake_g = [lambda *a, j=j: yg[j] for j in range(2)]
        J, g = build(fake_F, fake_g)
        lam_g = ca.MX.sym("lam_g", g.numel())
        free = ca.vertcat(*[ca.vec(v) for v in (*yx, *yo, *yg)])
        lag = lam_f * J + ca.dot(lam_g, g)
        h_rest = ca.triu(ca.hessian(lag, w)[0])
        ybar = ca.gradient(ca.dot(lam_g, g), free)
        # ȳ does not depend on the free symbols (g is linear in them); the rest's Hessian neither.
        rest = ca.Function("rest", [w, b, lam_f, lam_g, free], [h_rest, ybar])
        h_rest, ybar = rest(w, b, lam_f, lam_g, ca.DM.zeros(free.numel()))

        offs = np.cumsum([0] + [v.numel() for v in (*yx, *yo, *yg)]).tolist()
        seg = [ybar[offs[i]:offs[i + 1]] for i in range(6)]
        blocks, rows_cols = [h_rest], [self._pattern(h_rest.sparsity(), None)]
        for j in range(2):
            Z = ca.vertcat(X[j][:, :-1], U[j][:, :-1], U[j][:, 1:], ca.repmat(H[j], 1, N))
            M = self._obs[j][1]
            hf = self._hf[j](Z, b, ca.reshape(seg[j], NX, N), ca.reshape(seg[2 + j], self._obs[j][0] * M, N))
            blocks.append(hf)
            rows_cols.append(self._pattern(hf.sparsity(), self._interval_index(j)))
            hg = self._hg[j](ca.vertcat(X[j], U[j]), b, ca.reshape(seg[4 + j], 2, N + 1))
            blocks.append(hg)
            rows_cols.append(self._pattern(hg.sparsity(), self._node_index(j)))
        r = np.concatenate([rc[0] for rc in rows_cols])
        c = np.concatenate([rc[1] for rc in rows_cols])
        assert np.all(r <= c), "block orders must follow w's order"
        n = L.size
        total = ca.Sparsity.triplet(n, n, r.tolist(), c.tolist())
        # Each block's nonzeros go to their place in the total; shared places add up.
        lin = c * n + r
        tr, tc = (np.array(v) for v in total.get_triplet())
        order = {int(k): i for i, k in enumerate(tc * n + tr)}
        dst = np.array([order[int(k)] for k in lin])
        S = ca.DM(ca.Sparsity.triplet(total.nnz(), len(dst), dst.tolist(), list(range(len(dst)))), 1.0)
        nz = ca.vertcat(*[blk.nz[:] for blk in blocks])
        hess = ca.MX(total, ca.mtimes(S, nz))
        return ca.Function("nlp_hess_l", [w, b, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def _interval_index(self, j: int) -> np.ndarray:
        """w-index of block variable i of interval k: an (N, 23) array."""
        L, N = self.layout, self.N
        k = np.arange(N)[:, None]
        x = L.x[j].start + NX * k + np.arange(NX)
        u0 = L.u[j].start + NU * k + np.arange(NU)
        u1 = u0 + NU
        h = np.full((N, 1), L.h.start + j)
        return np.hstack([x, u0, u1, h])

    def _node_index(self, j: int) -> np.ndarray:
        L, N = self.layout, self.N
        k = np.arange(N + 1)[:, None]
        return np.hstack([L.x[j].start + NX * k + np.arange(NX), L.u[j].start + NU * k + np.arange(NU)])

    @staticmethod
    def _pattern(sp: ca.Sparsity, index: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) in w of each nonzero of ``sp``, in CasADi's nonzero order. A mapped block
        is nb × (nb·K): block k's local (a, c) is w-entry (index[k, a], index[k, c])."""
        r, c = (np.array(v) for v in sp.get_triplet())
        if index is None:
            return r, c
        nb = index.shape[1]
        k, cl = np.divmod(c, nb)
        return index[k, r], index[k, cl]
