#!/usr/bin/env python3
"""An independent check of the incremental synthesis on the chain of four
masses (models/chain.toml; issue 47, "the chain's synthesis fixed"): its own
model code (the chain built from its masses, springs, dampers and stop, not
read from the model file), CVXPY for the modelling and SCS (not Clarabel)
for the solve, numpy for every check; compared with
`tandem-synth solve --model models/chain.toml --method incremental
--maximize-decay --max-gain G`.

    python3 -m venv /tmp/cvx && /tmp/cvx/bin/pip install cvxpy
    cargo build --release -p tandem-synth
    /tmp/cvx/bin/python scripts/check_chain_cvxpy.py

Not part of CI (it needs PyPI). For each bound G it prints Tandem's gain's
certified rate beside the rate an own bisection certifies for that gain
(must agree within 1 %), and the fastest rate at which the same synthesis
LMIs give a point numpy accepts here (a lower bound only: SCS's points
often break an LMI; Tandem's rate must not fall 1 % short of it). Exits 1
if either fails. Measured 2026-12-22: docs/model.md, "Any PWA pair"."""
import json
import subprocess
import sys

import cvxpy as cp
import numpy as np

SYNTH = "target/release/tandem-synth"
MODEL = "models/chain.toml"
MARGIN, COND = 1e-6, 1e6
SPRING, DAMPER, STOP = 10.0, 1.0, 50.0


def modes():
    """Four unit masses in a row, each tied to the one before (the first to
    the wall) by SPRING and DAMPER; the last meets a stop spring STOP past
    p4 = 0.05 (engaged). States p1, v1, ..., p4, v4; a force on each mass."""
    n = 8
    free = np.zeros((n, n))
    for i in range(4):
        free[2 * i, 2 * i + 1] = 1.0
    links = [(None, 0), (0, 1), (1, 2), (2, 3)]
    for left, right in links:
        for a, b in ((right, left), (left, right)):
            if a is None:
                continue
            free[2 * a + 1, 2 * a] -= SPRING
            free[2 * a + 1, 2 * a + 1] -= DAMPER
            if b is not None:
                free[2 * a + 1, 2 * b] += SPRING
                free[2 * a + 1, 2 * b + 1] += DAMPER
    engaged = free.copy()
    engaged[7, 6] -= STOP
    b = np.zeros((n, 4))
    for i in range(4):
        b[2 * i + 1, i] = 1.0
    return [free, engaged], b


def solve(problem):
    try:
        problem.solve(solver=cp.SCS, eps_abs=1e-9, eps_rel=1e-9, max_iters=200000)
    except cp.error.SolverError:
        return False
    return problem.status in ("optimal", "optimal_inaccurate")


def certifies(loops, alpha):
    """One P, I <= P <= COND I, every loop's LMI <= -MARGIN I, checked by numpy."""
    n = loops[0].shape[0]
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n), P << COND * np.eye(n)]
    for a in loops:
        m = a.T @ P + P @ a + 2 * alpha * P
        cons.append((m + m.T) / 2 << -MARGIN * np.eye(n))
    if not solve(cp.Problem(cp.Minimize(0), cons)) or P.value is None:
        return False
    p = (P.value + P.value.T) / 2
    return np.linalg.eigvalsh(p).min() > 0 and all(
        np.linalg.eigvalsh(a.T @ p + p @ a + 2 * alpha * p).max() < 0 for a in loops)


def bisect(feasible, hi):
    if not feasible(0.0):
        return None
    lo = 0.0
    while hi - lo > 1e-4 * max(lo, 1e-3):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo


def rate(k):
    a, b = modes()
    loops = [aq + b @ k for aq in a]
    abscissa = max(np.linalg.eigvals(l).real.max() for l in loops)
    if abscissa >= 0:
        return None
    return bisect(lambda alpha: certifies(loops, alpha), -abscissa)


def synthesizes(alpha, bound):
    """A_q S + S A_q^T + B R + R^T B^T + 2 alpha S <= -MARGIN I, I <= S <= COND I,
    [[t I, R], [R^T, S]] >= 0, t <= bound^2; K = R S^-1 checked by its own rate."""
    a, b = modes()
    n, m = 8, 4
    S = cp.Variable((n, n), symmetric=True)
    R = cp.Variable((m, n))
    t = cp.Variable()
    cons = [S >> np.eye(n), S << COND * np.eye(n), t <= bound ** 2,
            cp.bmat([[t * np.eye(m), R], [R.T, S]]) >> 0]
    for aq in a:
        lmi = aq @ S + S @ aq.T + b @ R + R.T @ b.T + 2 * alpha * S
        cons.append((lmi + lmi.T) / 2 << -MARGIN * np.eye(n))
    if not solve(cp.Problem(cp.Minimize(t), cons)) or S.value is None:
        return None
    k = R.value @ np.linalg.inv((S.value + S.value.T) / 2)
    if np.linalg.norm(k, 2) > bound * (1 + 1e-6):
        return None
    # A gain counts only where its own P certifies it (SCS calls points
    # that break an LMI "optimal_inaccurate").
    return k if certifies([aq + b @ k for aq in a], alpha) else None


def main():
    failed = 0
    for bound in (100.0, 1000.0):
        out = subprocess.run(
            [SYNTH, "solve", "--model", MODEL, "--method", "incremental", "--maximize-decay",
             "--max-gain", str(bound), "--json"],
            capture_output=True, text=True, check=True)
        found = json.loads(out.stdout)
        k = np.array(found["K"])
        ours = found["certified_decay_rate"]
        recertified = rate(k)
        fastest = bisect(lambda alpha: synthesizes(alpha, bound) is not None, 100.0)
        norm = np.linalg.norm(k, 2)
        same = recertified is not None and abs(ours - recertified) <= 0.01 * recertified
        short = fastest is not None and ours < 0.99 * fastest
        failed += (not same) + short + (norm > bound * (1 + 1e-6))
        print(f"|K| <= {bound:g}: tandem's K (|K|_2 = {norm:.4f}) certified at {ours:.6f} 1/s "
              f"by tandem, {recertified} here ({'ok' if same else 'BAD'}); the synthesis "
              f"LMIs feasible here up to {fastest} 1/s ({'BAD' if short else 'ok'})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
