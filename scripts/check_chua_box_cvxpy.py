#!/usr/bin/env python3
"""An independent check of Chua's box certificates (issue 47): its own
double scroll at each corner of a box of alpha and beta (not
models/chua.toml), CVXPY for the modelling and SCS (not Clarabel) for the
solve, numpy for the check; compared with `tandem-synth certify --model
models/chua.toml --gains G --uncertain BOX` for the incremental gain under
|K| <= 50 and for the robust gain over alpha = 8..10.

    python3 -m venv /tmp/cvx && /tmp/cvx/bin/pip install cvxpy
    cargo build --release -p tandem-synth
    /tmp/cvx/bin/python scripts/check_chua_box_cvxpy.py

Not part of CI (it needs PyPI). Prints one line per case and exits 1 if a
rate differs by more than 1 %, one side certifies what the other does not,
or the robust gain is slower over its box than the nominal gain."""
import itertools
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

from check_chua_cvxpy import M0, M1, bisect, certifies, report

SYNTH = "target/release/tandem-synth"
MODEL = "models/chua.toml"
NOMINAL = {"alpha": 9.0, "beta": 100.0 / 7.0}


def modes(alpha, beta):
    """The three cells' A (slopes m1, m0, m1 of h) and B at one corner."""
    def a(slope):
        return np.array([[-alpha * slope, alpha, 0.0], [1.0, -1.0, 1.0], [0.0, -beta, 0.0]])
    return [a(M1), a(M0), a(M1)], np.array([[1.0], [0.0], [0.0]])


def corners(region):
    names = sorted(region)
    for values in itertools.product(*(region[n] for n in names)):
        yield {**NOMINAL, **dict(zip(names, values))}


def box_rate(k, region):
    """One P at every corner and cell, bisected on the rate."""
    loops = []
    for corner in corners(region):
        a, b = modes(corner["alpha"], corner["beta"])
        loops += [aq + b @ k for aq in a]
    abscissa = max(np.linalg.eigvals(l).real.max() for l in loops)
    if abscissa >= 0:
        return None
    return bisect(lambda alpha: certifies(loops, alpha), -abscissa)


def synth(*args):
    out = subprocess.run([SYNTH, *args, "--model", MODEL, "--json"], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


def parse(text):
    region = {}
    for entry in text.split(","):
        name, bounds = entry.split("=")
        region[name] = [float(v) for v in bounds.split(":")]
    return region


def main():
    failed = 0
    with tempfile.TemporaryDirectory() as scratch:
        nominal = os.path.join(scratch, "incremental.toml")
        robust = os.path.join(scratch, "robust.toml")
        synth("solve", "--method", "incremental", "--max-gain", "50", "-o", nominal)
        synth("solve", "--method", "robust", "--uncertain", "alpha=8:10", "--max-gain", "50",
              "-o", robust)
        rates = {}
        for name, gains in (("incremental", nominal), ("robust", robust)):
            boxes = ["alpha=8:10", "alpha=8:10,beta=12:16"] if name == "incremental" \
                else ["alpha=8:10"]
            for text in boxes:
                found = synth("certify", "--gains", gains, "--uncertain", text)
                k = np.array(found["K"])
                ours = found["robust_decay_rate"]
                theirs = box_rate(k, parse(text))
                rates[(name, text)] = ours
                failed += report(f"{name} gain over {text}", ours, theirs)
    faster = rates[("robust", "alpha=8:10")] >= rates[("incremental", "alpha=8:10")]
    print(f"{'ok ' if faster else 'BAD'} the robust gain over alpha=8:10 is at least as fast "
          f"({rates[('robust', 'alpha=8:10')]} vs {rates[('incremental', 'alpha=8:10')]})")
    failed += not faster
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
