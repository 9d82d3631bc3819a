"""hopsy on one activation-sampling task, for ``cargo bench --bench sampler``.

The set {a : A a = b, lo <= a <= hi} is read from TASK.json (keys A, b, lo,
hi, as the service solves it) and sampled the way a hopsy user does it: the
box as inequalities, the torque equation by ``add_equality_constraints``,
PolyRound's rounding (``hopsy.round``), then CHAINS chains of uniform
coordinate hit-and-run from the rounded set's Chebyshev centre, SAMPLES in
all, THINNING steps apart, on one process and one thread. Where hopsy's
equality elimination fails (PolyRound's simplification on GLPK reports the
43-muscle leg's sets infeasible) it is given the set without its equality,
as G z <= h (keys G, h) in the coordinates z of an orthonormal null-space
basis (a = x0 + N z, the service's), and the report says ``"form": "z"``.
ROUNDING is ``round`` or ``none``.

Usage: sampler_hopsy.py TASK.json SAMPLES.f64 SAMPLES THINNING CHAINS ROUNDING SEED
Writes the samples (of a, or of z with form z; chain by chain, row-major,
float64 little-endian) and prints a JSON line with the CPU seconds of the
rounding (with the elimination) and of the sampling (``time.process_time``;
imports not counted).
"""

import json
import os
import sys
import time

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import hopsy  # noqa: E402
import numpy as np  # noqa: E402


def main():
    task_path, out_path = sys.argv[1], sys.argv[2]
    samples, thinning, chains = int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
    rounding, seed = sys.argv[6], int(sys.argv[7])
    with open(task_path) as f:
        t = json.load(f)
    a_eq, b_eq = np.array(t["A"], dtype=float), np.array(t["b"], dtype=float)
    lo, hi = np.array(t["lo"], dtype=float), np.array(t["hi"], dtype=float)
    g, h = np.array(t["G"], dtype=float), np.array(t["h"], dtype=float)
    n = len(lo)
    c0 = time.process_time()
    try:
        problem = hopsy.Problem(np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([hi, -lo]))
        problem = hopsy.add_equality_constraints(problem, a_eq, b_eq)
        form = "a"
    except ValueError:
        problem = hopsy.Problem(g, h)
        form = "z"
    if rounding == "round":
        problem = hopsy.round(problem)
    c1 = time.process_time()
    start = hopsy.compute_chebyshev_center(problem)
    mcs = [
        hopsy.MarkovChain(problem, hopsy.UniformCoordinateHitAndRunProposal, starting_point=start)
        for _ in range(chains)
    ]
    rngs = [hopsy.RandomNumberGenerator(seed, c) for c in range(chains)]
    _, states = hopsy.sample(mcs, rngs, n_samples=samples // chains, thinning=thinning, n_procs=1)
    c2 = time.process_time()
    states = np.asarray(states, dtype="<f8")
    states.tofile(out_path)
    if form == "a":
        violation = float(np.abs(states.reshape(-1, n) @ a_eq.T - b_eq).max())
    else:
        violation = float((states.reshape(-1, g.shape[1]) @ g.T - h).max())
    print(
        json.dumps(
            {
                "hopsy": hopsy.__version__,
                "rounding": rounding,
                "dimension": int(problem.A.shape[1]),
                "round_cpu_s": c1 - c0,
                "sample_cpu_s": c2 - c1,
                "shape": list(states.shape),
                "form": form,
                "max_violation": violation,
            }
        )
    )


if __name__ == "__main__":
    main()
