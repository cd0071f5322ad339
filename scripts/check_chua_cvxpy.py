#!/usr/bin/env python3
"""An independent computation of Chua's circuit's certificates (docs/model.md,
"Any PWA pair"), for the acceptance of issue 34: its own model code (the
double scroll from alpha, beta, m0, m1, not models/chua.toml), CVXPY for the
modelling and SCS (not Clarabel) for the solve, numpy for the check;
compared with `tandem-synth certify --model` and `solve --model`.

    python3 -m venv /tmp/cvx && /tmp/cvx/bin/pip install cvxpy
    cargo build --release -p tandem-synth
    /tmp/cvx/bin/python scripts/check_chua_cvxpy.py

Not part of CI (it needs PyPI). Prints one line per case and exits 1 if a
rate differs by more than 1 % or one side certifies what the other does not."""
import json
import subprocess
import sys

import cvxpy as cp
import numpy as np

SYNTH = "target/release/tandem-synth"
MODEL = "models/chua.toml"
ALPHA, BETA, M0, M1 = 9.0, 100.0 / 7.0, -1.0 / 7.0, 2.0 / 7.0
MARGIN, COND = 1e-6, 1e6


def modes():
    """x1' = alpha (x2 - h(x1)) + v, x2' = x1 - x2 + x3, x3' = -beta x2; h has
    slope m0 for |x1| < 1 and m1 outside: the A of each cell, and B."""
    def a(slope):
        return np.array([[-ALPHA * slope, ALPHA, 0.0], [1.0, -1.0, 1.0], [0.0, -BETA, 0.0]])
    return [a(M1), a(M0), a(M1)], np.array([[1.0], [0.0], [0.0]])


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
    [[t, R], [R^T, S]] >= 0, t <= bound^2; K = R S^-1 checked by its own rate."""
    a, b = modes()
    S = cp.Variable((3, 3), symmetric=True)
    R = cp.Variable((1, 3))
    t = cp.Variable((1, 1))
    cons = [S >> np.eye(3), S << COND * np.eye(3), t <= bound ** 2,
            cp.bmat([[t, R], [R.T, S]]) >> 0]
    for aq in a:
        m = aq @ S + S @ aq.T + b @ R + R.T @ b.T + 2 * alpha * S
        cons.append((m + m.T) / 2 << -MARGIN * np.eye(3))
    if not solve(cp.Problem(cp.Minimize(0), cons)) or S.value is None:
        return None
    # SCS labels points that break an LMI by 0.1 "optimal_inaccurate":
    # only a point numpy finds inside every inequality counts.
    s, r = (S.value + S.value.T) / 2, R.value
    inside = np.linalg.eigvalsh(s).min() >= 1 - 1e-6 and all(
        np.linalg.eigvalsh(aq @ s + s @ aq.T + b @ r + r.T @ b.T + 2 * alpha * s).max() < 0
        for aq in a)
    k = r @ np.linalg.inv(s)
    return k if inside and np.linalg.norm(k, 2) <= bound * (1 + 1e-6) else None


def cells():
    """H (n x r, the normals as columns) and |h| of each cell: x1 < -1,
    |x1| < 1 (two hyperplanes), x1 > 1; and each cell's affine term b."""
    e1 = np.array([[1.0], [0.0], [0.0]])
    jump = ALPHA * (M0 - M1)
    return [(e1, np.array([1.0]), jump * e1[:, 0]),
            (np.hstack([e1, -e1]), np.array([1.0, 1.0]), np.zeros(3)),
            (-e1, np.array([1.0]), -jump * e1[:, 0])]


def theorem_feasible(k, alpha=1e-4):
    """LMIs (11) and (12) of docs/model.md over the 9 mode pairs, one S and
    R = K S (K given) or R free (K None), every inequality <= -MARGIN I."""
    a, b = modes()
    n = 3
    S = cp.Variable((n, n), symmetric=True)
    R = cp.Variable((1, n)) if k is None else k @ S
    cons, lmis = [S >> MARGIN * np.eye(n)], [S]

    def neg(m):
        lmis.append(-m)
        cons.append((m + m.T) / 2 << -MARGIN * np.eye(m.shape[0]))
    for i, (hi, ahi, bi) in enumerate(cells()):
        for j, (hj, ahj, bj) in enumerate(cells()):
            ri, rj = hi.shape[1], hj.shape[1]
            e, f = cp.Variable(ri), cp.Variable(rj)
            beta, xi = cp.Variable(), cp.Variable()
            cons += [e <= -MARGIN, f <= -MARGIN, beta <= -MARGIN, xi <= -MARGIN]
            cons += [cp.abs(v) <= 1e6 for v in (e, f, beta, xi)]
            E, F = cp.diag(e), cp.diag(f)
            X = cp.reshape(xi, (1, 1), order="F")
            neg(cp.bmat([[X, xi * ahi[None, :], xi * ahj[None, :]],
                         [xi * ahi[:, None], E / 2, np.zeros((ri, rj))],
                         [xi * ahj[:, None], np.zeros((rj, ri)), F / 2]]))
            bij = (bi - bj)[:, None]
            d = a[i] @ S + S @ a[i].T + b @ R + R.T @ b.T + alpha * S - xi * (bij @ bij.T)
            shi = S @ hi
            z = lambda r, c: np.zeros((r, c))
            rows = [
                [d, a[i] - a[j], shi, z(n, rj), xi * bij @ ahi[None, :] - shi / 2,
                 xi * bij @ ahj[None, :]],
                [(a[i] - a[j]).T, beta * np.eye(n), hi, hj, -hi / 2, -hj / 2],
                [shi.T, hi.T, 2 * E, z(ri, rj), z(ri, ri), z(ri, rj)],
                [z(rj, n), hj.T, z(rj, ri), 2 * F, z(rj, ri), z(rj, rj)],
                [(xi * bij @ ahi[None, :] - shi / 2).T, -hi.T / 2, z(ri, ri), z(ri, rj),
                 E / 2 - xi * np.outer(ahi, ahi), -xi * np.outer(ahi, ahj)],
                [(xi * bij @ ahj[None, :]).T, -hj.T / 2, z(rj, ri), z(rj, rj),
                 -xi * np.outer(ahj, ahi), F / 2 - xi * np.outer(ahj, ahj)],
            ]
            neg(cp.bmat(rows))
    if not solve(cp.Problem(cp.Minimize(0), cons)) or S.value is None:
        return False
    # Only a point numpy finds inside every inequality counts (SCS calls
    # points that break one "optimal_inaccurate").
    return all(np.linalg.eigvalsh((m.value + m.value.T) / 2).min() > 0 for m in lmis)


def synth(args):
    out = subprocess.run([SYNTH, *args, "--model", MODEL, "--json"], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


def agree(ours, theirs):
    if ours is None or theirs is None:
        return ours is None and theirs is None
    return abs(ours - theirs) <= 0.01 * max(ours, theirs)


def report(name, ours, theirs):
    ok = agree(ours, theirs)
    print(f"{'ok ' if ok else 'BAD'} {name:34} tandem {ours}  independent {theirs}")
    return not ok


def main():
    failed = 0
    for k in (0.0, 5.0, 10.0, 20.0, 40.0):
        ours = synth(["certify", f"--gain=-{k},0,0"])["certified_decay_rate"]
        failed += report(f"certify K = -{k:g} e1", ours, rate(np.array([[-k, 0.0, 0.0]])))
    for k in (0.0, 5.0, 10.0, 20.0):
        ours = synth(["certify", f"--gain=-{k},0,0"])["theorem_feasible"]
        theirs = theorem_feasible(np.array([[-k, 0.0, 0.0]]))
        ok = ours == theirs
        failed += not ok
        print(f"{'ok ' if ok else 'BAD'} Theorem 4.1 with K = -{k:g} e1         "
              f"tandem {ours}  independent {theirs}")
    ours = synth(["solve", "--method", "theorem"])["theorem_feasible"]
    theirs = theorem_feasible(None)
    failed += ours != theirs
    print(f"{'ok ' if ours == theirs else 'BAD'} Theorem 4.1 synthesis              "
          f"tandem {ours}  independent {theirs}")
    for bound in (20.0, 50.0):
        ours = synth(["solve", "--method", "incremental", "--max-gain", str(bound)])
        found = {}

        def feasible(alpha):
            k = synthesizes(alpha, bound)
            if k is not None:
                found[alpha] = k
            return k is not None
        best = bisect(feasible, 20.0)
        theirs = rate(found[best]) if best is not None else None
        failed += report(f"solve incremental |K| <= {bound:g}", ours["certified_decay_rate"],
                         theirs)
    print(f"{failed} disagreements")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
