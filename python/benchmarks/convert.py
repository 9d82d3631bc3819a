"""Conversion speed (run by ``cargo bench --bench opensim``): loading
gait2392, its right leg (7 dofs, 43 muscles) at one posture after the model
has loaded (target <= 1 s), and the 211-frame walk with per-frame moment arms,
-dL/dq and lengths (target <= 10 s), and with the endpoint Jacobian and the
muscles' physiology per frame as well. Every conversion includes its checks
(the `conversion` report). Prints the median wall and CPU time of several runs."""

import os
import statistics
import sys
import time

from musclefeas.convert import convert_model, convert_motion, load

DIR = os.environ.get("MUSCLEFEAS_OPENSIM", os.path.join(os.path.dirname(__file__), "../../../shared/opensim"))
GAIT = os.path.join(DIR, "gait2392_thelen2003muscle.osim")
WALK = os.path.join(DIR, "subject01_walk1_ik.mot")
LEG = [
    "hip_flexion_r",
    "hip_adduction_r",
    "hip_rotation_r",
    "knee_angle_r",
    "ankle_angle_r",
    "subtalar_angle_r",
    "mtp_angle_r",
]


def timed(f, runs):
    walls, cpus = [], []
    for _ in range(runs):
        w, c = time.perf_counter(), time.process_time()
        out = f()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return out, statistics.median(walls), statistics.median(cpus)


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            text = f.read()
    except OSError:
        return "unknown CPU"
    name = next((ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("model name")), "?")
    flags = next((ln for ln in text.splitlines() if ln.startswith("flags")), "")
    simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    return f"{name} ({simd}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f})"


def main():
    print(cpu_name())
    om, w, c = timed(lambda: load(GAIT), 3)
    print(f"load gait2392_thelen2003muscle.osim: median wall {w:.3f} s, CPU {c:.3f} s (3 runs)")
    posture = {"hip_flexion_r": 20, "knee_angle_r": -30, "ankle_angle_r": 10}
    m, w, c = timed(lambda: convert_model(om, LEG, "calcn_r", posture=posture), 5)
    print(
        f"model: right leg at one posture, {len(m['dofs'])} dofs x {len(m['muscles'])} muscles "
        f"(auto of 92): median wall {w:.3f} s, CPU {c:.3f} s (5 runs; target 1 s)"
    )
    t, w, c = timed(lambda: convert_motion(om, WALK, LEG), 3)
    print(
        f"motion: walk, {len(t['times'])} frames x {len(t['dofs'])} dofs x {len(t['muscles'])} muscles "
        f"per-frame moment arms and lengths: median wall {w:.3f} s, CPU {c:.3f} s (3 runs; target 10 s)"
    )
    t, w, c = timed(lambda: convert_motion(om, WALK, LEG, endpoint="calcn_r", strengths="physiology"), 3)
    print(
        f"motion: the same with per-frame endpoint Jacobians, force scales and passive forces: "
        f"median wall {w:.3f} s, CPU {c:.3f} s (3 runs)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
