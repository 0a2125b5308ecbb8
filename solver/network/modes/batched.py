"""Finite differences over batched path flights (kernels_dynamic.path_ends, kernels_rotating.path_ends_rot).

The terminal refinement and the margin polish fit a few unknowns (hat-function weights or arc commands) to
the end of a whole path flight. Their gradients fly the k perturbed paths in one parallel kernel call instead
of k Python-driven flights: on 2 threads, with no Python call per arc.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

MEMO_SIZE = 8   # points whose values and Jacobians are kept (an optimiser asks for the same point repeatedly)


def forward_points(x: np.ndarray, step: float, lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """(X, h): rows X[i] = x + h_i e_i with |h_i| = step, towards x's sign (scipy's convention for relative
    steps; + at 0), flipped where that leaves [lower, upper]."""
    h = np.where(x >= 0.0, step, -step)
    h = np.where((x + h > upper) | (x + h < lower), -h, h)
    return x[None, :] + np.diag(h), h


class Evaluations:
    """f(X) -> (B, m): the values of a batch of unknowns' rows X (B, k), one flight a row. value(x) and
    jacobian(x) (m, k) by forward differences, memoised; `flights` counts the rows flown. near(x, X), if given,
    is f(X) for rows X near x, computed knowing x (e.g. flying only what differs from x's flight)."""

    def __init__(self, f: Callable[[np.ndarray], np.ndarray], step: float, lower=-np.inf, upper=np.inf,
                 near: Callable | None = None):
        self.f, self.step, self.lower, self.upper, self.near = f, step, lower, upper, near
        self.flights = 0
        self._values: dict = {}
        self._jacobians: dict = {}

    def _remember(self, memo: dict, key: bytes, v: np.ndarray) -> np.ndarray:
        if len(memo) >= MEMO_SIZE:
            memo.pop(next(iter(memo)))
        memo[key] = v
        return v

    def batch(self, X: np.ndarray) -> np.ndarray:
        self.flights += X.shape[0]
        return np.asarray(self.f(np.ascontiguousarray(X, dtype=float)), float)

    def value(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        key = x.tobytes()
        if key not in self._values:
            self._remember(self._values, key, self.batch(x[None])[0])
        return self._values[key].copy()

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        key = x.tobytes()
        if key not in self._jacobians:
            X, h = forward_points(x, self.step, self.lower, self.upper)
            if self.near is None:
                F = self.batch(X)
            else:
                self.flights += X.shape[0]
                F = np.asarray(self.near(x, np.ascontiguousarray(X, dtype=float)), float)
            self._remember(self._jacobians, key, (F - self.value(x)[None, :]).T / h[None, :])
        return self._jacobians[key].copy()
