#!/usr/bin/env python3
"""scipy's HiGHS on the LPs of benches/lp_sizes.rs, in the same run (it calls this).

Reads a JSON file {"a": [[...n...] x m], "taus": [[...m...] x D], "muscles": [...],
"alpha": a}: per direction the max-force LP (max c s.t. A x - c tau = 0, 0 <= x <= 1,
c >= 0), then for each muscle the min and max of x_j s.t. A x = alpha c tau,
0 <= x <= 1, one linprog call each, as a Python user would. Prints one JSON line:
microseconds per LP (process CPU time, the fastest of 3 rounds; the caller runs
this with one BLAS thread, whose idle spinning would otherwise count) and the
optimal values, so the caller can check them against its own.
"""
import json, sys, time
import numpy as np
from scipy.optimize import linprog


def main():
    spec = json.load(open(sys.argv[1]))
    A = np.array(spec["a"], float)
    rows, n = A.shape
    alpha = spec["alpha"]
    best = float("inf")
    for _ in range(3):
        values, lps = [], 0
        t = time.process_time()
        for tau in spec["taus"]:
            tau = np.array(tau, float)
            r = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([A, -tau[:, None]]),
                        b_eq=np.zeros(rows), bounds=[(0, 1)] * n + [(0, None)],
                        method="highs")
            lps += 1
            c = r.x[-1]
            values.append(c)
            b = alpha * c * tau
            for j in spec["muscles"]:
                for s in (1.0, -1.0):
                    cost = np.zeros(n)
                    cost[j] = s
                    r = linprog(cost, A_eq=A, b_eq=b, bounds=[(0, 1)] * n, method="highs")
                    lps += 1
                    values.append(r.x[j])
        best = min(best, (time.process_time() - t) * 1e6 / lps)
    us = best
    print(json.dumps({"us_per_lp": us, "lps": lps, "values": values}))


if __name__ == "__main__":
    main()
