"""Shared test helpers: the independent numpy reference of the strict hierarchy.

The reference solves the levels highest first with an orthonormal null-space
basis from the SVD (Z_k = Z_{k-1} V_k[:, rank:]); a level's step is
Z V_r Σ_r⁻¹ U_rᵀ b undamped, or Z V_r Σ_r (Σ_r² + λ²)⁻¹ U_rᵀ b damped: the damped
pseudo-inverse of the rank-revealed part of J̃ = J Z (docs/design.md#hierarchy).
Singular values below max(abs_tol, rel_tol × the largest of the level) count as
zero. It shares no code with teamstack (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Sequence, Tuple

import numpy as np

ReferenceLevel = Tuple[np.ndarray, np.ndarray, float]  # (J (m, n), desired rate (m,), damping λ)


@dataclass
class ReferenceSolution:
    qdot: np.ndarray
    ranks: List[int] = field(default_factory=list)   # rank of J_k Z_{k-1} per level
    jbars: List[np.ndarray] = field(default_factory=list)  # J̄_k = J_k Z_{k-1} Z_{k-1}ᵀ per level


def hierarchy_reference(levels: Sequence[ReferenceLevel], n: int | None = None, *,
                        abs_tol: float = 1e-12, rel_tol: float = 1e-10) -> ReferenceSolution:
    """Strict-hierarchy solution of ``levels`` (highest first) -> q̇, ranks and J̄s."""
    if n is None:
        n = levels[0][0].shape[1]
    qdot = np.zeros(n)
    Z = np.eye(n)
    out = ReferenceSolution(qdot)
    for J, d, lam in levels:
        J = np.asarray(J, dtype=float).reshape(-1, n)
        out.jbars.append(J @ Z @ Z.T)
        if J.shape[0] == 0 or Z.shape[1] == 0:
            out.ranks.append(0)
            continue
        Jt = J @ Z  # m x r: the level in the coordinates of the remaining null space
        u, s, vt = np.linalg.svd(Jt, full_matrices=True)
        rank = int(np.sum(s > max(abs_tol, rel_tol * (s.max() if s.size else 0.0))))
        out.ranks.append(rank)
        b = np.asarray(d, dtype=float) - J @ qdot
        sr = s[:rank]
        gain = sr / (sr * sr + lam * lam) if lam > 0 else 1.0 / sr
        qdot = qdot + Z @ (vt[:rank].T @ ((u[:, :rank].T @ b) * gain))
        Z = Z @ vt[rank:].T
    out.qdot = qdot
    return out


def hierarchy_ref(levels: Sequence[ReferenceLevel], n: int | None = None, **tol) -> np.ndarray:
    """q̇ of :func:`hierarchy_reference`."""
    return hierarchy_reference(levels, n, **tol).qdot


def crowd_rows(p: np.ndarray, vmax: float, gamma: float, ds: float, sides: int):
    """Rows of the antipodal crowd at positions p (N x 2): a regular `sides`-gon speed limit per
    robot (Js q̇ <= us) and a unit-norm barrier row per pair that can bind within the speed
    limit (Jb q̇ >= lows; pairs with gamma (d - ds) > 2 vmax left out)."""
    N = len(p)
    a = 2 * np.pi * np.arange(sides) / sides
    Js = np.kron(np.eye(N), np.c_[np.cos(a), np.sin(a)])
    us = np.full(N * sides, vmax * np.cos(np.pi / sides))
    rows, lows = [], []
    for i in range(N):
        for j in range(i + 1, N):
            d = np.linalg.norm(p[i] - p[j])
            if gamma * (d - ds) > 2 * vmax:
                continue
            u = (p[i] - p[j]) / d
            r = np.zeros(2 * N)
            r[2 * i:2 * i + 2], r[2 * j:2 * j + 2] = u / np.sqrt(2), -u / np.sqrt(2)
            rows.append(r)
            lows.append(-gamma * (d - ds) / np.sqrt(2))
    return Js, us, np.array(rows).reshape(-1, 2 * N), np.array(lows)
