"""Where the multiple-shooting variables of (7.32) sit in the NLP vector w."""

from __future__ import annotations

from typing import overload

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

    @overload
    def X(self, w: ca.MX, j: int) -> ca.MX: ...
    @overload
    def X(self, w: np.ndarray, j: int) -> np.ndarray: ...

    def X(self, w: np.ndarray | ca.MX, j: int) -> np.ndarray | ca.MX:
        return ca.reshape(w[self.x[j]], NX, self.n + 1) if isinstance(w, ca.MX) else np.reshape(
            w[self.x[j]], (self.n + 1, NX)
        ).T

    @overload
    def U(self, w: ca.MX, j: int) -> ca.MX: ...
    @overload
    def U(self, w: np.ndarray, j: int) -> np.ndarray: ...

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


class ScenarioLayout:
    """Where the shared durations and controls, and each scenario's states, sit in w of the
    multi-scenario OCP (6.7)."""

    def __init__(self, n: int, scenarios: int) -> None:
        self.n, self.scenarios = n, scenarios
        nx_ph, nu_ph = NX * (n + 1), NU * (n + 1)
        self.h = slice(0, 2)
        self.u = [slice(2 + j * nu_ph, 2 + (j + 1) * nu_ph) for j in range(2)]
        first = self.u[1].stop
        self.x = [[slice(first + (2 * s + j) * nx_ph, first + (2 * s + j + 1) * nx_ph) for j in range(2)]
                  for s in range(scenarios)]
        self.states = [slice(xs[0].start, xs[1].stop) for xs in self.x]
        """Scenario s's states of both phases, one block."""
        self.size = first + scenarios * 2 * nx_ph

    def X(self, w: ca.MX, s: int, j: int) -> ca.MX:
        return ca.reshape(w[self.x[s][j]], NX, self.n + 1)

    def U(self, w: ca.MX, j: int) -> ca.MX:
        return ca.reshape(w[self.u[j]], NU, self.n + 1)
