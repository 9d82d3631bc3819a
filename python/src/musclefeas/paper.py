"""The paper's analyses through the service: Valero-Cuevas, Cohn, Yngvason &
Lawrence (2015), J Biomech 48:2887, on the published models.

    python -m musclefeas.paper --base http://127.0.0.1:8080 --out DIR [--models ../shared/models]

writes into DIR the figure panels the service draws (Figure 2: a cat's
feasible force set with its sagittal slice and its vectormap; Figure 3: mean
and SD across the three cats; Figure 4: three muscles' bounds and activation at
maximal force; Figure 7: the disc throw's fibre velocities) and ``claims.md``
/ ``claims.json``: each claim of the paper beside the service's number.
``--directions`` and ``--iterations`` set the size (the paper's: 10,000
directions; the defaults here are the figures' 2,000 and 1,000).

Fibre velocities are in the physical sign (positive = lengthening): the paper
labels the same numbers with the opposite words (docs/methods.md).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .client import Client

CATS = ("cat-birdy", "cat-nikey", "cat-russl")
#: The muscles of the paper's Figure 4 are not named in its text; these are
#: the cat's soleus, vastus lateralis (named in its discussion) and tibialis anterior.
FIGURE4_MUSCLES = ("sol", "vl", "ta")
ALPHAS = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
#: Width of the alpha = 1 bound range above which the activation at maximal
#: force is counted as not unique (the bound LPs' accuracy is about 1e-7).
UNIQUE_TOLERANCE = 1e-6
#: "The directions of maximal force": those where the mean exceeds this share
#: of its peak (as `feasibility::paper_claims_peak_force_and_sd_across_cats`).
NEAR_MAX = 0.7


def _post(c: Client, models: Path, name: str, motion: bool = False) -> str:
    path = models / f"{name}.json"
    return (c.post_motion(path) if motion else c.post_model(path))["id"]


def _figure(c: Client, job: dict[str, Any], name: str, out: Path, file: str, **params: Any) -> str:
    (out / file).write_bytes(c.figure(job, name, **params))
    return file


def cats(c: Client, models: Path, out: Path, directions: int) -> tuple[list[dict[str, Any]], list[str]]:
    """Figures 2-4 and the cats' claims."""
    ids = {cat: _post(c, models, cat) for cat in CATS}
    figures: list[str] = []
    maps = {}
    for cat, mid in ids.items():
        job = c.wait(
            c.submit("vectormap", model=mid, directions={"fibonacci": directions}, alphas=ALPHAS), progress=False
        )
        maps[cat] = (job, c.result(job))
    birdy_job, birdy = maps["cat-birdy"]
    poly = c.wait(c.submit("polytope", model=ids["cat-birdy"], slice_normal=[0, 0, 1]), progress=False)
    figures.append(_figure(c, poly, "polytope.png", out, "figure2_polytope.png"))
    figures.append(_figure(c, birdy_job, "max_force.png", out, "figure2_max_force.png"))
    stats_job = c.wait(
        c.submit("vectormap_stats", models=list(ids.values()), directions={"fibonacci": directions}), progress=False
    )
    stats = c.result(stats_job)
    figures.append(_figure(c, stats_job, "mean_max_force.png", out, "figure3_mean.png"))
    figures.append(_figure(c, stats_job, "sd_max_force.png", out, "figure3_sd.png"))
    for m in FIGURE4_MUSCLES:
        figures.append(_figure(c, birdy_job, "bounds.png", out, f"figure4_bounds_{m}.png", muscle=m))
        figures.append(_figure(c, birdy_job, "activation_at_max.png", out, f"figure4_at_max_{m}.png", muscle=m))

    claims: list[dict[str, Any]] = []
    for cat, (_, vm) in maps.items():
        claims.append(
            {
                "claim": f"{cat}: peak static force",
                "paper": "c. 60 N",
                "ours": round(float(np.nanmax(vm["max_force"])), 1),
                "units": "N",
            }
        )
    mean, sd = stats["mean_max_force"], stats["sd_max_force"]
    near_max = mean > NEAR_MAX * np.nanmax(mean)
    claims += [
        {
            "claim": "mean across cats: peak force",
            "paper": "c. 60 N",
            "ours": round(float(np.nanmax(mean)), 1),
            "units": "N",
        },
        {
            "claim": "largest SD across cats where the mean exceeds 70 % of its peak",
            "paper": "in the range of 20 N",
            "ours": round(float(np.nanmax(sd[near_max])), 1),
            "units": "N",
        },
        {"claim": "largest SD across cats", "paper": "c. 20 N", "ours": round(float(np.nanmax(sd)), 1), "units": "N"},
        {
            "claim": "share of directions with SD below 5 N",
            "paper": "most directions",
            "ours": round(float(np.mean(sd < 5.0)), 3),
            "units": "fraction",
        },
    ]
    for cat, (_, vm) in maps.items():
        width = np.asarray(vm["width_at_max"], dtype=float)
        claims.append(
            {
                "claim": f"{cat}: directions whose activation at maximal force is unique (alpha = 1 ranges < 1e-6)",
                "paper": "unique in every direction",
                "ours": round(float(np.mean(width < UNIQUE_TOLERANCE)), 3),
                "units": "fraction",
            }
        )
    return claims, figures


def throw(c: Client, models: Path, out: Path, iterations: int) -> tuple[list[dict[str, Any]], list[str]]:
    """Figure 7 and the disc throw's claims."""
    arm, motion = _post(c, models, "human-arm-17"), _post(c, models, "disc-throw", motion=True)
    params = {
        "model": arm,
        "motion": motion,
        "threshold": 5,
        "monte_carlo": {"iterations": iterations, "moment_arm_spread": 0.25, "seed": 1},
        # The paper's convergence test: INFRA's running mean of its fastest
        # (physically shortening) velocity.
        "convergence_muscle": "INFRA",
        "convergence_quantity": "peak_shortening",
    }
    job = c.wait(c.submit("fiber_velocity", **params), progress=False)
    res = c.result(job)
    figures = [
        _figure(c, job, "velocity_heatmap.png", out, "figure7_heatmap.png"),
        _figure(c, job, "velocity_traces.png", out, "figure7_traces.png"),
    ]
    exceeding = sorted({e["muscle"] for e in res["exceeding"]})
    infra = res["monte_carlo"]["INFRA"]
    conv = res["monte_carlo_info"]["convergence"]
    claims = [
        {
            "claim": "muscles beyond 5 fibre lengths/s (nominal)",
            "paper": "multiple",
            "ours": f"{len(exceeding)}: {', '.join(exceeding)}",
            "units": "",
        },
        {
            "claim": "INFRA: fastest velocity (physical sign; the paper's 'lengthening')",
            "paper": "beyond 5 fibre lengths/s",
            "ours": round(float(np.min(res["nominal"]["INFRA"])), 2),
            "units": "fibre lengths/s",
        },
        {
            "claim": "INFRA: iterations (of the Monte Carlo, ±25 % moment arms) beyond 5 fibre lengths/s",
            "paper": "high velocities persist",
            "ours": round(float(infra["exceed_fraction"]), 3),
            "units": "fraction",
        },
        {
            "claim": "iterations for INFRA's running mean to stay within 2 %",
            "paper": "12",
            "ours": int(conv["iterations_to_converge"]),
            "units": "iterations",
        },
    ]
    return claims, figures


def write_table(claims: list[dict[str, Any]], out: Path) -> None:
    (out / "claims.json").write_text(json.dumps(claims, indent=1) + "\n")
    lines = ["| claim | paper | ours | units |", "|---|---|---|---|"]
    lines += [f"| {c['claim']} | {c['paper']} | {c['ours']} | {c['units']} |" for c in claims]
    (out / "claims.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m musclefeas.paper", description=__doc__.split("\n\n")[0])
    p.add_argument("--base", default=os.environ.get("BASE", "http://127.0.0.1:8080"), help="the service's URL")
    p.add_argument("--out", required=True, type=Path, help="directory for the figures and claims.md")
    p.add_argument("--models", type=Path, default=Path("../shared/models"), help="the published models")
    p.add_argument("--token", default=os.environ.get("MUSCLEFEAS_TOKEN"), help="bearer token, if the service needs one")
    p.add_argument("--directions", type=int, default=2000, help="Fibonacci directions per vectormap")
    p.add_argument("--iterations", type=int, default=1000, help="Monte Carlo iterations of the throw")
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    c = Client(a.base, token=a.token)
    cat_claims, cat_figures = cats(c, a.models, a.out, a.directions)
    throw_claims, throw_figures = throw(c, a.models, a.out, a.iterations)
    write_table(cat_claims + throw_claims, a.out)
    print(f"wrote {len(cat_figures) + len(throw_figures)} figures and claims.md into {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
