"""IPOPT's derivatives of (7.32), assembled from per-interval and per-node blocks.

CasADi's own derivatives colour the whole NLP; because consecutive shooting intervals share a
control node (piecewise linear controls), the Hessian of the Lagrangian then needs 27 directions
and the constraint Jacobian 37 in every interval. Here each shooting interval (7.32e) is
differentiated on its own 23 variables (x_k, u_k, u_{k+1}, T_j) and each node's ground reaction
(7.20)–(7.25) on its 18 (for the Hessian; the Jacobian leaves those to CasADi), and the blocks
are summed into the NLP's matrices: the same matrices, with fewer directions through the
dynamics' derivatives, the bulk of an iteration. The maps enter the constraints only linearly,
so the rest of (7.32) is differentiated with their outputs held as free symbols Y, and
g = g(w, Y(w)) by the chain rule.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from ..dynamics.multibody import NU, NX
from ..transcription.multiple_shooting import Segment
from .layout import Layout

BuildConstraints = Callable[[list, list], tuple[ca.MX, ca.MX]]
"""(interval maps, node maps) → (objective, g): (7.31) and (7.17)–(7.32f) around the given maps."""


def _inputs(f: ca.Function, sizes: list[int], scale_last: float | None) -> tuple[ca.MX, ca.MX, ca.MX]:
    """(z, b, vec f(z₁, …, b)) on z = vertcat(zᵢ). With ``scale_last`` the last input enters f
    divided by it (h = T_j/N)."""
    z = ca.MX.sym("z", sum(sizes))
    b = ca.MX.sym("b", f.size1_in(f.n_in() - 1))
    parts = ca.vertsplit(z, np.cumsum([0, *sizes]).tolist())
    if scale_last is not None:
        parts[-1] = parts[-1] / scale_last
    outs = f(*parts, b)
    return z, b, ca.vertcat(*[ca.vec(o) for o in (outs if isinstance(outs, tuple) else (outs,))])


def _hessian_block(f: ca.Function, sizes: list[int], scale_last: float | None) -> ca.Function:
    """(z, b, ȳ) → triu ∇²_z ȳᵀ vec f."""
    z, b, y = _inputs(f, sizes, scale_last)
    ybar = ca.MX.sym("ybar", y.numel())
    return ca.Function(f"hess_{f.name()}", [z, b, ybar], [ca.triu(ca.hessian(ca.dot(ybar, y), z)[0])])


def _jacobian_block(f: ca.Function, sizes: list[int], scale_last: float | None) -> ca.Function:
    """(z, b) → (vec f, ∂ vec f/∂z) by forward mode with unit seeds, as CasADi's column colouring
    of the whole NLP does: the same arithmetic for every entry, so the same Jacobian to the last bit."""
    z, b, y = _inputs(f, sizes, scale_last)
    return ca.Function(f"jac_{f.name()}", [z, b], [y, ca.jtimes(y, z, ca.DM.eye(z.numel()))])


def _padded_hessian(f: ca.Function, m: int) -> ca.Function:
    """``_hessian_block`` ``f`` taking ȳ of length m ≥ its own (the rest ignored)."""
    z, b, ybar = ca.MX.sym("z", f.size1_in(0)), ca.MX.sym("b", f.size1_in(1)), ca.MX.sym("ybar", m)
    return ca.Function(f"{f.name()}_{m}", [z, b, ybar], [f(z, b, ybar[:f.size1_in(2)])])


def _padded_jacobian(f: ca.Function, m: int) -> ca.Function:
    """``_jacobian_block`` ``f`` with its outputs padded by structural zeros to m rows."""
    z, b = ca.MX.sym("z", f.size1_in(0)), ca.MX.sym("b", f.size1_in(1))
    y, jac = f(z, b)
    pad = m - y.size1()
    return ca.Function(f"{f.name()}_{m}", [z, b],
                       [ca.vertcat(y, ca.MX(pad, 1)), ca.vertcat(jac, ca.MX(pad, z.numel()))])


def block_places(sp: ca.Sparsity, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) in the NLP's matrix of each nonzero of a mapped block (m × nb·K, CasADi's
    nonzero order): block k's local (a, c) belongs at (rows[k, a], cols[k, c])."""
    r, c = (np.array(v, dtype=int) for v in sp.get_triplet())
    k, cl = np.divmod(c, cols.shape[1])
    return rows[k, r], cols[k, cl]


def assemble_blocks(shape: tuple[int, int], values: list[ca.MX],
              entries: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]) -> ca.MX:
    """The sparse matrix with Σ weight·v[src] at each (row, col); v = the values' nonzeros, one
    (row, col, src, weight) tuple of arrays per value, src counted within that value."""
    offs = np.cumsum([0] + [v.nnz() for v in values])
    r, c, src, wt = (np.concatenate([e[i] + (offs[k] if i == 2 else 0) for k, e in enumerate(entries)])
                     for i in range(4))
    total = ca.Sparsity.triplet(*shape, r.tolist(), c.tolist())
    tr, tc = (np.array(v, dtype=int) for v in total.get_triplet())
    slot = dict(zip((tc * shape[0] + tr).tolist(), range(total.nnz()), strict=True))
    dst = [slot[k] for k in (c * shape[0] + r).tolist()]
    S = ca.DM.triplet(dst, src.tolist(), ca.DM(wt), total.nnz(), int(offs[-1]))
    return ca.MX(total, ca.mtimes(S, ca.vertcat(*[v.nz[:] for v in values])))


class BlockDerivatives:
    """``hessian()`` and ``jacobian()``: IPOPT's nlp_hess_l and nlp_jac_g for (7.32)."""

    def __init__(self, layout: Layout, segments: list[list[Segment]], grfs: list[ca.Function],
                 par: tuple[str, int], w: ca.MX, b: ca.MX, X: list[ca.MX], U: list[ca.MX],
                 H: ca.MX, build: BuildConstraints) -> None:
        L, N = layout, layout.n
        self.n, self.N, self.w, self.b, self.X, self.U, self.H = L.size, N, w, b, X, U, H
        # Every interval of both phases is one item of one map, phase 1's intervals and then
        # phase 2's; a Switch picks each item's interval function (its "case"). CasADi's thread
        # map gives each thread a contiguous run of items, so a phase's dearer landing interval
        # (``OCPOptions.landing_substeps``) costs each thread the same instead of one thread alone.
        cases: list[ca.Function] = []
        case_of: list[int] = []
        for seg in segments:
            for F, count in seg:
                case_of += [len(cases)] * count
                cases.append(F)
        n_obs = [F.size_out(1)[0] * F.size_out(1)[1] for F in cases]
        self._m = NX + max(n_obs)
        """Rows of an item's outputs (x_f, then its observations), the longest case's; shorter
        cases are padded with structural zeros."""
        self._case = ca.DM(case_of).T
        self._item_obs = np.array([n_obs[c] for c in case_of]).reshape(2, N)
        hf = [_padded_hessian(_hessian_block(F, [NX, NU, NU, 1], N), self._m) for F in cases]
        jf = [_padded_jacobian(_jacobian_block(F, [NX, NU, NU, 1], N), self._m) for F in cases]
        self._hf = ca.Function.conditional("hess_intervals", hf, hf[-1]).map(2 * N, *par)
        self._jf = ca.Function.conditional("jac_intervals", jf, jf[-1]).map(2 * N, *par)
        # The nodes' ground reactions likewise: both phases' nodes in one map.
        hg = [_hessian_block(G, [NX, NU], None) for G in grfs]
        self._hg = ca.Function.conditional("hess_nodes", hg, hg[-1]).map(2 * (N + 1), *par)
        self._node_case = ca.DM(np.repeat([0, 1], N + 1)).T
        # Where each interval's first observation sits among its phase's.
        m0 = [np.concatenate([[0], np.cumsum(mj)[:-1]]) for mj in self._item_obs]

        # The constraints with every map output a free symbol.
        yx = [ca.MX.sym(f"yx{j}", NX, N) for j in range(2)]
        yo = [ca.MX.sym(f"yo{j}", segments[j][0][0].size_out(1)[0], int(self._item_obs[j].sum())) for j in range(2)]
        yg = [ca.MX.sym(f"yg{j}", 2, N + 1) for j in range(2)]
        fake_F = [lambda *a, j=j: (yx[j], yo[j]) for j in range(2)]
        J, gexpr = build(fake_F, [lambda *a, j=j: yg[j] for j in range(2)])
        self.ng = gexpr.numel()
        free = [ca.vec(v) for v in (yx[0], yo[0], yg[0], yx[1], yo[1], yg[1])]
        Y = ca.vertcat(*free)
        self._J, self._g, self._Y = J, gexpr, Y
        # For the Jacobian only the intervals' outputs are free; the ground reactions are real.
        self._g_f = build(fake_F, [G.map(N + 1, *par) for G in grfs])[1]
        self._Y_f = ca.vertcat(*[ca.vec(v) for v in (yx[0], yo[0], yx[1], yo[1])])
        start = np.cumsum([0] + [v.numel() for v in free])
        # Per item, where its outputs (x_f, then the observations) sit in Y; −1 on padded rows.
        self._yrows_f = np.full((2 * N, self._m), -1, dtype=int)
        k = np.arange(N)
        for j in range(2):
            for kk in range(N):
                rows = np.concatenate([start[3 * j] + NX * kk + np.arange(NX),
                                       start[3 * j + 1] + m0[j][kk] + np.arange(self._item_obs[j][kk])])
                self._yrows_f[j * N + kk, :len(rows)] = rows
        kn = np.arange(N + 1)[:, None]
        self._yrows_g = np.vstack([start[3 * j + 2] + 2 * kn + np.arange(2) for j in range(2)])
        # Per item, its variables x_k, u_k, u_{k+1}, T_j in w.
        self._cols_f = np.vstack([np.hstack([L.x[j].start + NX * k[:, None] + np.arange(NX),
                                             L.u[j].start + NU * k[:, None] + np.arange(NU),
                                             L.u[j].start + NU * (k[:, None] + 1) + np.arange(NU),
                                             np.full((N, 1), L.h.start + j)]) for j in range(2)])
        self._cols_g = np.vstack([np.hstack([L.x[j].start + NX * kn + np.arange(NX),
                                             L.u[j].start + NU * kn + np.arange(NU)]) for j in range(2)])

    def _interval_inputs(self) -> ca.MX:
        """Every item's (x_k, u_k, u_{k+1}, T_j), a column per interval, phase 1's first."""
        X, U, H, N = self.X, self.U, self.H, self.N
        return ca.horzcat(*[ca.vertcat(X[j][:, :N], U[j][:, :N], U[j][:, 1:], ca.repmat(H[j], 1, N))
                            for j in range(2)])

    def _node_inputs(self) -> ca.MX:
        """Every node's (x_k, u_k), phase 1's first."""
        return ca.horzcat(*[ca.vertcat(self.X[j], self.U[j]) for j in range(2)])

    def hessian(self) -> ca.Function:
        """(w, b, λ_f, λ_g) → triu ∇²_w (λ_f J + λ_gᵀ g)."""
        w, b, n = self.w, self.b, self.n
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.ng)
        h_rest = ca.triu(ca.hessian(lam_f * self._J + ca.dot(lam_g, self._g), w)[0])
        ybar = ca.gradient(ca.dot(lam_g, self._g), self._Y)
        # Neither depends on Y: g is linear in it.
        rest = ca.Function("hess_rest", [w, b, lam_f, lam_g, self._Y], [h_rest, ybar])
        h_rest, ybar = rest(w, b, lam_f, lam_g, ca.DM.zeros(self._Y.numel()))
        values = [h_rest]
        r, c = (np.array(v, dtype=int) for v in h_rest.sparsity().get_triplet())
        entries = [(r, c, np.arange(len(r)), np.ones(len(r)))]
        # Padded rows read a zero appended to ȳ.
        rows = np.where(self._yrows_f < 0, self._Y.numel(), self._yrows_f)
        ybar0 = ca.vertcat(ybar, 0)
        hv = self._hf(self._case, self._interval_inputs(), b,
                      ca.reshape(ybar0[rows.ravel().tolist()], rows.shape[1], rows.shape[0]))
        yg = self._yrows_g
        hg = self._hg(self._node_case, self._node_inputs(), b,
                      ca.reshape(ybar[yg.ravel().tolist()], yg.shape[1], yg.shape[0]))
        for v, cols in ((hv, self._cols_f), (hg, self._cols_g)):
            values.append(v)
            r, c = block_places(v.sparsity(), cols, cols)
            assert np.all(r <= c), "a block's variables must follow w's order"
            entries.append((r, c, np.arange(len(r)), np.ones(len(r))))
        hess = assemble_blocks((n, n), values, entries)
        return ca.Function("nlp_hess_l", [w, b, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def jacobian(self) -> ca.Function:
        """(w, b) → (g, ∂g/∂w) = (g(w, Y), ∂g/∂w + ∂g/∂Y · ∂Y/∂w) over the intervals' outputs Y.
        The ground reactions stay in CasADi's own Jacobian: computed here, their entries differed
        from it in the last bits, and that was enough to send a cold solve to another minimum."""
        w, b = self.w, self.b
        dg_dY = ca.Function("dg_dY", [w, b, self._Y], [ca.jacobian(self._g, self._Y)])
        G = dg_dY(np.zeros(self.n), np.zeros(self.b.numel()), np.zeros(self._Y.numel()))
        into: dict[int, list[tuple[int, float]]] = {}
        for gi, fi, v in zip(*G.sparsity().get_triplet(), G.nonzeros(), strict=True):
            into.setdefault(fi, []).append((gi, v))
        yv, jv = self._jf(self._case, self._interval_inputs(), b)
        fr, wc = block_places(jv.sparsity(), self._yrows_f, self._cols_f)
        # Each output enters g in the rows where ∂g/∂Y is nonzero, with that weight (none for padding).
        rr, cc, src, wt = [], [], [], []
        for i, (fi, ci) in enumerate(zip(fr.tolist(), wc.tolist(), strict=True)):
            for gi, gw in into.get(fi, []):
                rr.append(gi)
                cc.append(ci)
                src.append(i)
                wt.append(gw)
        values = [jv]
        entries = [(np.array(rr), np.array(cc), np.array(src), np.array(wt))]
        # Y_f = (x_f, observations) of phase 1, then of phase 2: every interval's x_f, then every
        # interval's observations, interval after interval.
        N = self.N
        Yv = ca.vertcat(*[ca.vertcat(ca.vec(yv[:NX, j * N:(j + 1) * N]),
                                     *[yv[NX:NX + int(self._item_obs[j][k]), j * N + k] for k in range(N)])
                          for j in range(2)])
        rest = ca.Function("jac_rest", [w, b, self._Y_f], [self._g_f, ca.jacobian(self._g_f, w)])
        g, j_rest = rest(w, b, Yv)
        r, c = (np.array(v, dtype=int) for v in j_rest.sparsity().get_triplet())
        values.insert(0, j_rest)
        entries.insert(0, (r, c, np.arange(len(r)), np.ones(len(r))))
        jac = assemble_blocks((self.ng, self.n), values, entries)
        return ca.Function("nlp_jac_g", [w, b], [g, jac], ["x", "p"], ["g", "jac_g_x"])
