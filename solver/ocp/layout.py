"""Where the multiple-shooting variables of (7.32) sit in the NLP vector w."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics.multibody import NU, NX


class Layout:
    """Where X_j, U_j and the phase durations sit in the NLP vector w."""

    def __init__(self, n: int) -> None:
        self.n = n
        nx_ph, nu_ph = NX * (n + 1), NU * (n + 1)
        self.x = [slice(j * (nx_ph + nu_ph), j * (nx_ph + nu_ph) + nx_ph) for j in range(2)]
        self.u = [slice(s.stop, s.stop + nu_ph) for s in self.x]
        self.h = slice(self.u[1].stop, self.u[1].stop + 2)
        self.size = self.h.stop

    def X(self, w: np.ndarray | ca.MX, j: int) -> np.ndarray | ca.MX:
        return ca.reshape(w[self.x[j]], NX, self.n + 1) if isinstance(w, ca.MX) else np.reshape(
            w[self.x[j]], (self.n + 1, NX)
        ).T

    def U(self, w: np.ndarray | ca.MX, j: int) -> np.ndarray | ca.MX:
        return ca.reshape(w[self.u[j]], NU, self.n + 1) if isinstance(w, ca.MX) else np.reshape(
            w[self.u[j]], (self.n + 1, NU)
        ).T

    def pack(self, X: list[np.ndarray], U: list[np.ndarray], h: np.ndarray) -> np.ndarray:
        w = np.zeros(self.size)
        for j in range(2):
            w[self.x[j]] = np.asarray(X[j]).T.ravel()
            w[self.u[j]] = np.asarray(U[j]).T.ravel()
        w[self.h] = h
        return w
