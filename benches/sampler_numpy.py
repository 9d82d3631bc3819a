"""Hit-and-run in numpy, as a Python user would write it: one chain on the
polytope {x0 + N z : lo <= x0 + N z <= hi} exported by `benches/sampler.rs`.

Usage: sampler_numpy.py POLYTOPE.json SAMPLES.f64 STEPS THINNING
Writes the kept samples (STEPS / THINNING rows of the free muscles' activations,
float64 little-endian, row-major) and prints {"wall_s": ...} for the walk alone.
"""

import json
import sys
import time

import numpy as np


def hit_and_run(basis, x0, lo, hi, z, steps, thinning, rng):
    a = x0 + basis @ z
    kept = []
    for step in range(1, steps + 1):
        v = basis @ rng.standard_normal(basis.shape[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - a) / v
            t2 = (hi - a) / v
        t_min = np.max(np.minimum(t1, t2))
        t_max = np.min(np.maximum(t1, t2))
        a = a + rng.uniform(t_min, t_max) * v
        if step % thinning == 0:
            kept.append(a.copy())
    return np.array(kept)


def main():
    poly_path, out_path, steps, thinning = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    with open(poly_path) as f:
        p = json.load(f)
    basis = np.array(p["basis"], dtype=float)
    x0, lo, hi = (np.array(p[k], dtype=float) for k in ("x0", "lo", "hi"))
    z = np.array(p["start"], dtype=float)
    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    samples = hit_and_run(basis, x0, lo, hi, z, steps, thinning, rng)
    wall = time.perf_counter() - t0
    samples.astype("<f8").tofile(out_path)
    print(json.dumps({"wall_s": wall, "numpy": np.__version__}))


if __name__ == "__main__":
    main()
