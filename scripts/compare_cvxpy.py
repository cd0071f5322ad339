#!/usr/bin/env python3
"""Theorem 4.1 (LMIs (11) and (12), MODEL.md) in CVXPY, to time the same
problem with another modelling tool next to tandem-synth. Not part of CI:
`pip install cvxpy` first, then `python3 scripts/compare_cvxpy.py`.
Same data, margin (1e-6) and variable box (1e6) as synth/src/pwa_theorem.rs."""
import time
import numpy as np
import cvxpy as cp

m1, m2, c, c1, k, k2, d2 = 100.0, 1.0, 2.0, 2.0, 10.0, 10.0, 0.01
A1 = np.array([[0, 1, 0, 0], [-k / m1, -(c + c1) / m1, k / m1, c / m1], [0, 0, 0, 1], [k / m2, c / m2, -k / m2, -c / m2]])
A2 = A1.copy(); A2[3, 2] = -(k + k2) / m2
A = [A1, A2]
b = [np.zeros((4, 1)), np.array([[0], [0], [0], [k2 * d2 / m2]])]
B = np.array([[0], [1 / m1], [0], [0]])
H = [np.array([[0], [0], [1], [0]]), np.array([[0], [0], [-1], [0]])]
h = [d2, d2]  # |h_q|
alpha, eps, box = 1e-4, 1e-6, 1e6


def problem():
    S = cp.Variable((4, 4), symmetric=True)
    R = cp.Variable((1, 4))
    cons = [S >> eps * np.eye(4), cp.abs(R) <= box, cp.abs(S) <= box]
    for i in range(2):
        for j in range(2):
            E, F, beta, xi = (cp.Variable((1, 1)) for _ in range(4))
            cons += [E <= -eps, F <= -eps, beta <= -eps, xi <= -eps]
            for v in (E, F, beta, xi):
                cons.append(cp.abs(v) <= box)
            L11 = cp.bmat([[xi, xi * h[i], xi * h[j]], [xi * h[i], E / 2, np.zeros((1, 1))], [xi * h[j], np.zeros((1, 1)), F / 2]])
            cons.append((L11 + L11.T) / 2 << -eps * np.eye(3))
            Aij, bij = A[i] - A[j], b[i] - b[j]
            D = A[i] @ S + S @ A[i].T + B @ R + R.T @ B.T + alpha * S - xi * (bij @ bij.T)
            SH = S @ H[i]
            z41, z11 = np.zeros((4, 1)), np.zeros((1, 1))
            rows = [
                [D, Aij, SH, z41, xi * bij * h[i] - SH / 2, xi * bij * h[j]],
                [Aij.T, beta * np.eye(4), H[i], H[j], -H[i] / 2, -H[j] / 2],
                [SH.T, H[i].T, 2 * E, z11, z11, z11],
                [z41.T, H[j].T, z11, 2 * F, z11, z11],
                [(xi * bij * h[i] - SH / 2).T, -H[i].T / 2, z11, z11, E / 2 - xi * h[i] ** 2, -xi * h[i] * h[j]],
                [(xi * bij * h[j]).T, -H[j].T / 2, z11, z11, -xi * h[i] * h[j], F / 2 - xi * h[j] ** 2],
            ]
            L12 = cp.bmat(rows)
            cons.append((L12 + L12.T) / 2 << -eps * np.eye(12))
    return cp.Problem(cp.Minimize(0), cons), S, R


for solver in ["CLARABEL", "SCS"]:
    if solver not in cp.installed_solvers():
        continue
    times = []
    for _ in range(5):
        prob, S, R = problem()
        t0 = time.perf_counter()
        prob.solve(solver=solver)
        times.append(time.perf_counter() - t0)
    K = R.value @ np.linalg.inv(S.value)
    print(f"cvxpy + {solver}: status {prob.status}, median {1e3 * sorted(times)[2]:.1f} ms "
          f"(solver {1e3 * prob.solver_stats.solve_time:.1f} ms), K = {np.round(K, 2)}")
