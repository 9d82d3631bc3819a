"""``motion_feasibility`` on gait2392's walk, right leg (7 dofs, 43 muscles),
all 211 frames: capacity, every muscle's range and the static optimum, POST
to succeeded as a client sees it (target <= 0.3 s), with in the same run
OpenSim's StaticOptimization on the same frames (AnalyzeTool, its default
convergence criterion; the whole body's 92 muscles and reserves, as a lab
runs it) and scipy's HiGHS with one LP per bound (timed on every 10th frame,
scaled to all 211) as ratios. The walk is low-pass filtered once at 6 Hz by
OpenSim and its joint moments are OpenSim's inverse dynamics
(``musclefeas-opensim torques``), as in python/tests/test_motion_so.py.

The service: $MUSCLEFEAS_URL, else one started here from $MUSCLEFEAS_BIN
(default ../target/release/musclefeas) on a free loopback port with a
temporary SQLite database. Run by ``cargo bench --bench opensim``."""

import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

from convert import GAIT, LEG, WALK, cpu_name  # noqa: E402
from scipy.optimize import linprog  # noqa: E402
from static_optimization import SO_LIMITS, StaticOptimization, lowpass  # noqa: E402

from musclefeas import Client  # noqa: E402
from musclefeas.convert import convert_model, convert_motion, load  # noqa: E402
from musclefeas.convert.dynamics import inverse_dynamics  # noqa: E402

RUNS = 5
SCIPY_EVERY = 10


def server(tmp):
    """(url, process or None): $MUSCLEFEAS_URL, or a server started here."""
    if os.environ.get("MUSCLEFEAS_URL"):
        return os.environ["MUSCLEFEAS_URL"], None
    binary = os.environ.get("MUSCLEFEAS_BIN", os.path.join(HERE, "..", "..", "target", "release", "musclefeas"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    db = os.path.join(tmp, "bench.db")
    proc = subprocess.Popen(
        [binary, "serve", "--listen", f"127.0.0.1:{port}", "--database", db],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    for _ in range(100):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.1).close()
            return url, proc
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"{binary} did not start listening on {url}")


def service_runs(client, model, motion, task, limits):
    """Wall times of POST -> succeeded, each on a freshly named copy of the
    motion (an identical request would return the finished job)."""
    walls = []
    for i in range(RUNS):
        mo = client.post_motion({**motion, "name": f"walk-bench-{time.time_ns()}-{i}"})
        start = time.perf_counter()
        job = client.submit("motion_feasibility", model=model, motion=mo["id"], task=task, activation_limits=limits)
        done = client.wait(job, progress=False, poll_s=30.0)
        walls.append(time.perf_counter() - start)
    return walls, done


def scipy_frames(motion, tau, f0, limits):
    """Seconds of HiGHS (linprog, one LP per bound) for the capacity and
    every range at every SCIPY_EVERY-th frame, and the frames timed."""
    lo, hi = limits
    arms = np.array(motion["moment_arms"])
    n = arms.shape[2]
    frames = range(0, len(arms), SCIPY_EVERY)
    start = time.perf_counter()
    for k in frames:
        a = arms[k] * f0
        t = tau[k]
        bounds = [(lo, hi)] * n
        linprog(np.r_[np.zeros(n), -1.0], A_eq=np.c_[a, -t], b_eq=np.zeros(len(t)), bounds=[*bounds, (0, None)])
        for j in range(n):
            for sign in (1.0, -1.0):
                linprog(sign * np.eye(n)[j], A_eq=a, b_eq=t, bounds=bounds, method="highs")
    return time.perf_counter() - start, len(frames)


def main():
    print(cpu_name())
    with tempfile.TemporaryDirectory(prefix="musclefeas-bench-") as tmp:
        mot = lowpass(WALK, os.path.join(tmp, "walk_6hz.mot"))
        om = load(GAIT)
        motion = convert_motion(om, mot, LEG)
        muscles = motion["muscles"]
        model_doc = convert_model(om, LEG, "calcn_r", muscles=muscles, name="gait2392-right-leg")
        id_sto = os.path.join(tmp, "id.sto")
        with open(id_sto, "w") as f:
            f.write(inverse_dynamics(load(GAIT), mot))
        url, proc = server(tmp)
        try:
            client = Client(url)
            model = client.post_model(model_doc)["id"]
            task = client.post_task(id_sto)["id"]
            limits = {m: list(SO_LIMITS) for m in muscles}
            walls, job = service_runs(client, model, motion, task, limits)
            res = client.result(job)
        finally:
            if proc is not None:
                proc.terminate()
                proc.wait()
        frames = len(res["time_s"])
        feasible = int(np.sum(res["feasible"]))
        service = statistics.median(walls)
        print(
            f"motion_feasibility: walk, {frames} frames x {len(LEG)} dofs x {len(muscles)} muscles, capacity, "
            f"every range and the optimum ({res['solves']} LPs and QPs; {feasible} frames feasible): POST -> "
            f"succeeded median {service:.3f} s ({min(walls):.3f}-{max(walls):.3f} s, {RUNS} runs; target 0.3 s)"
        )
        t0, t1 = float(res["time_s"][0]), float(res["time_s"][-1])
        so = StaticOptimization(GAIT, mot, t0, t1, LEG, muscles, physiology=False, tolerance=1e-4)
        print(
            "OpenSim StaticOptimization (AnalyzeTool, convergence 1e-4, the whole model: "
            "92 muscles, reserves on the 16 other coordinates) on the same "
            f"{len(so.times)} frames: {so.wall_s:.2f} s, {so.wall_s / service:.0f}x the service's time"
        )
        f0 = np.array([om.muscle[m].getMaxIsometricForce() for m in muscles])
        tau = np.array(res["tau"]).T
        secs, timed = scipy_frames(motion, tau, f0, SO_LIMITS)
        per_frame = secs / timed
        lps = timed * (1 + 2 * len(muscles))
        print(
            f"scipy linprog (HiGHS), one LP per bound: {timed} frames x {1 + 2 * len(muscles)} LPs in {secs:.2f} s "
            f"({secs / lps * 1e3:.2f} ms per LP), {per_frame * frames:.1f} s for all {frames} frames, "
            f"{per_frame * frames / service:.0f}x the service's time"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
