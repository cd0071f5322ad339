#!/usr/bin/env python3
"""An independent computation of the box certificate and the map
(docs/model.md, "Uncertain objects"), for the acceptance of issue 25: its
own model code, CVXPY for the modelling and SCS (not Clarabel) for the
solve, numpy for the check, on boxes and points of its own choosing;
compared with `tandem-synth certify --uncertain` and `map`.

    python3 -m venv /tmp/cvx && /tmp/cvx/bin/pip install cvxpy
    cargo build --release -p tandem-synth
    /tmp/cvx/bin/python scripts/check_box_cvxpy.py

Not part of CI (it needs PyPI). Prints one line per case and exits 1 if a
rate differs by more than 3 % or one side certifies what the other does not."""
import itertools
import json
import subprocess
import sys

import cvxpy as cp
import numpy as np

SYNTH = "target/release/tandem-synth"
NOMINAL = dict(m1=100.0, m2=1.0, c=2.0, c1=2.0, k=10.0, k2=10.0)
GAINS = {
    "paper": np.array([[-1700.3, -400.2, 783.0, -238.9]]),
    "comparison": np.array([[-35.2260, -6.5654, -12.1954, -9.8635]]),
}
MARGIN, COND = 1e-6, 1e6


def modes(p):
    m1, m2, c, c1, k, k2 = (p[n] for n in ("m1", "m2", "c", "c1", "k", "k2"))
    a1 = np.array([[0, 1, 0, 0],
                   [-k / m1, -(c + c1) / m1, k / m1, c / m1],
                   [0, 0, 0, 1],
                   [k / m2, c / m2, -k / m2, -c / m2]])
    a2 = a1.copy()
    a2[3, 2] = -(k + k2) / m2
    b = np.array([[0], [1 / m1], [0], [0]])
    return [a1, a2], b


def corners(region):
    names = sorted(region)
    for values in itertools.product(*(region[n] for n in names)):
        p = dict(NOMINAL)
        p.update(zip(names, values))
        yield p


def closed_loops(points, k):
    out = []
    for p in points:
        a, b = modes(p)
        out += [aq + b @ k for aq in a]
    return out


def certifies(loops, alpha):
    """One P, I <= P <= COND I, with every loop's LMI <= -MARGIN I, checked by numpy."""
    P = cp.Variable((4, 4), symmetric=True)
    cons = [P >> np.eye(4), P << COND * np.eye(4)]
    for a in loops:
        m = a.T @ P + P @ a + 2 * alpha * P
        cons.append((m + m.T) / 2 << -MARGIN * np.eye(4))
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        prob.solve(solver=cp.SCS, eps_abs=1e-9, eps_rel=1e-9, max_iters=200000)
    except cp.error.SolverError:
        return False
    if P.value is None:
        return False
    p = (P.value + P.value.T) / 2
    if np.linalg.eigvalsh(p).min() <= 0:
        return False
    return all(np.linalg.eigvalsh(a.T @ p + p @ a + 2 * alpha * p).max() < 0 for a in loops)


def rate(loops):
    abscissa = max(np.linalg.eigvals(a).real.max() for a in loops)
    if abscissa >= 0 or not certifies(loops, 0.0):
        return None
    lo, hi = 0.0, -abscissa
    while hi - lo > 1e-3 * max(lo, 1e-3):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if certifies(loops, mid) else (lo, mid)
    return lo


def synth(args):
    out = subprocess.run([SYNTH, *args, "--json"], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def agree(ours, theirs):
    if ours is None or theirs is None:
        return ours is None and theirs is None
    return abs(ours - theirs) <= 0.03 * max(ours, theirs)


def main():
    boxes = ["k=6:14", "k=5:20", "c=1.5:3", "k2=4:16", "m2=0.8:1.25",
             "k=8:12,c=1.5:2.5,k2=8:12", "k=2.5:3"]
    points = [("k", 3.0, 30.0, 4), ("k2", 50.0, 67.0, 2), ("c", 0.5, 6.0, 2)]
    failed = 0
    for gain, k in GAINS.items():
        for text in boxes:
            region = {n: tuple(map(float, r.split(":"))) for n, r in
                      (e.split("=") for e in text.split(","))}
            theirs = rate(closed_loops(corners(region), k))
            ours = synth(["certify", "--preset", gain, "--uncertain", text])["robust_decay_rate"]
            ok = agree(ours, theirs)
            failed += not ok
            print(f"{'ok ' if ok else 'BAD'} box {gain:10} {text:26} tandem {ours}  independent {theirs}")
        for name, lo, hi, n in points:
            mapped = synth(["map", "--preset", gain, "--over", f"{name}={lo}:{hi}",
                            "--points", str(n)])
            for row in mapped["gains"][0]["points"]:
                p = dict(NOMINAL)
                p[name] = row[name]
                theirs = rate(closed_loops([p], k))
                ours = row["rate"]
                ok = agree(ours, theirs)
                failed += not ok
                print(f"{'ok ' if ok else 'BAD'} map {gain:10} {name} = {row[name]:<8g}"
                      f"           tandem {ours}  independent {theirs}")
    print(f"{failed} disagreements")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
