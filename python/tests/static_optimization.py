"""OpenSim's own static optimization and what the motion tests compare with
it, on a model instance of their own: the walk low-pass filtered once by
OpenSim (so the postures, OpenSim's inverse dynamics and its static
optimization all see the same coordinates), the swing phase of a leg from
the foot's height, and AnalyzeTool with a StaticOptimization analysis whose
results are read back as arrays. Used by test_motion_so.py and
benchmarks/motion.py."""

import math
import os
import tempfile
import time

import numpy as np
import opensim

#: OpenSim's bounds on a muscle's control (Muscle.getMinControl and
#: getMaxControl of gait2392's Thelen muscles): static optimization's
#: activation limits.
SO_LIMITS = (0.01, 1.0)

#: Reserve actuators' optimal force (N m or N) on the coordinates outside the
#: analysed dofs: strong, so their share of the cost is negligible, and
#: outside the analysed block (no analysed muscle spans them), so they change
#: nothing in it.
RESERVE_FORCE = 1e4


def read_sto(path):
    """(labels without time, times, values frames x columns) of an OpenSim
    .sto/.mot table."""
    with open(path) as f:
        body = f.read().split("endheader\n", 1)[1].splitlines()
    labels = body[0].split("\t")
    rows = np.array([[float(x) for x in line.split()] for line in body[1:] if line.strip()])
    return [x.strip() for x in labels[1:]], rows[:, 0], rows[:, 1:]


def lowpass(mot, out, hz=6.0):
    """``mot`` low-pass filtered by OpenSim (Storage.pad, lowpassIIR at ``hz``,
    as its tools do) written to ``out`` with the original header and times."""
    st = opensim.Storage(mot)
    n, t0, t1 = st.getSize(), st.getFirstTime(), st.getLastTime()
    st.pad(n // 2)
    st.lowpassIIR(hz)
    st.crop(t0, t1)
    labels, times, _ = read_sto(mot)
    if st.getSize() != n:
        raise RuntimeError(f"filtering changed the frame count {n} -> {st.getSize()}")
    with open(mot) as f:
        header = f.read().split("endheader\n", 1)[0]
    with open(out, "w") as f:
        f.write(header + "endheader\n" + "\t".join(["time", *labels]) + "\n")
        for k in range(n):
            data = st.getStateVector(k).getData()
            f.write("\t".join([f"{times[k]:.8f}"] + [f"{data.get(i):.10f}" for i in range(len(labels))]) + "\n")
    return out


def trim(mot, out, t0, t1):
    """The frames of ``mot`` with t0 <= t <= t1 (header's nRows updated)."""
    with open(mot) as f:
        header, body = f.read().split("endheader\n", 1)
    lines = body.splitlines()
    keep = [line for line in lines[1:] if line.strip() and t0 - 1e-9 <= float(line.split()[0]) <= t1 + 1e-9]
    header = "\n".join(f"nRows={len(keep)}" if h.startswith("nRows=") else h for h in header.split("\n"))
    with open(out, "w") as f:
        f.write(header + "endheader\n" + lines[0] + "\n" + "\n".join(keep) + "\n")
    return out


def swing(osim, mot, side="r", clearance=0.015):
    """(first, last) time of the longest run of frames of ``mot`` in which
    both the calcaneus's and the toes' origins of leg ``side`` are more than
    ``clearance`` m above their lowest heights in the motion: the swing, where
    the foot carries no ground reaction and inverse dynamics without measured
    forces is right for that leg. (At heel strike, the foot dorsiflexed, the
    calcaneus's origin is about 1.2 cm above its height with the foot flat:
    1.5 cm leaves the contact out.)"""
    model = opensim.Model(osim)
    s = model.initSystem()
    labels, times, values = read_sto(mot)
    cs = model.getCoordinateSet()
    with open(mot) as f:
        degrees = "inDegrees=yes" in f.read().split("endheader", 1)[0]
    heights = []
    for row in values:
        for label, v in zip(labels, row):
            if cs.contains(label):
                c = cs.get(label)
                rotational = c.getMotionType() == 1
                c.setValue(s, math.radians(v) if degrees and rotational else v, False)
        model.realizePosition(s)
        heights.append(
            [model.getBodySet().get(b).getPositionInGround(s).get(1) for b in (f"calcn_{side}", f"toes_{side}")]
        )
    h = np.asarray(heights)
    up = (h > h.min(axis=0) + clearance).all(axis=1)
    best, start = (0, -1), None
    for k, u in enumerate([*up, False]):
        if u and start is None:
            start = k
        elif not u and start is not None:
            best = max(best, (k - start, start))
            start = None
    length, first = best
    if length == 0:
        raise ValueError(f"{mot}: the {side} foot never leaves the ground")
    return float(times[first]), float(times[first + length - 1])


class StaticOptimization:
    """OpenSim's StaticOptimization (AnalyzeTool) on the motion ``mot`` from
    t0 to t1 with model ``osim``: min sum of activations to the power
    ``exponent`` (2: squares) with the model's control bounds, ``physiology`` its
    use_muscle_physiology, ``tolerance`` its convergence criterion, the
    coordinates not in ``dofs`` carrying reserve actuators. After it has
    run: ``times``, ``activations`` and ``forces`` (frames x ``muscles``, N)
    and ``wall_s`` (the tool's run, model loading included)."""

    def __init__(self, osim, mot, t0, t1, dofs, muscles, physiology=False, tolerance=1e-10, exponent=2.0):
        model = opensim.Model(osim)
        cs = model.getCoordinateSet()
        for i in range(cs.getSize()):
            name = cs.get(i).getName()
            if name in dofs:
                continue
            reserve = opensim.CoordinateActuator(name)
            reserve.setName(f"{name}_reserve")
            reserve.setOptimalForce(RESERVE_FORCE)
            reserve.setMinControl(-math.inf)
            reserve.setMaxControl(math.inf)
            model.addForce(reserve)
        model.finalizeConnections()
        with tempfile.TemporaryDirectory(prefix="musclefeas-so-") as tmp:
            model_path = os.path.join(tmp, "model.osim")
            model.printToXML(model_path)
            tool = opensim.AnalyzeTool()
            tool.setName("so")
            tool.setModelFilename(model_path)
            tool.setCoordinatesFileName(os.path.abspath(mot))
            tool.setLowpassCutoffFrequency(-1.0)
            tool.setInitialTime(t0)
            tool.setFinalTime(t1)
            tool.setResultsDir(tmp)
            so = opensim.StaticOptimization()
            so.setStartTime(t0)
            so.setEndTime(t1)
            so.setUseMusclePhysiology(physiology)
            so.setActivationExponent(exponent)
            so.setConvergenceCriterion(tolerance)
            so.setMaxIterations(10000)
            tool.updAnalysisSet().cloneAndAppend(so)
            setup = os.path.join(tmp, "setup.xml")
            tool.printToXML(setup)
            wall = time.perf_counter()
            if not opensim.AnalyzeTool(setup).run():
                raise RuntimeError("OpenSim's AnalyzeTool failed")
            self.wall_s = time.perf_counter() - wall
            labels, self.times, act = read_sto(os.path.join(tmp, "so_StaticOptimization_activation.sto"))
            flabels, _, force = read_sto(os.path.join(tmp, "so_StaticOptimization_force.sto"))
        self.muscles = list(muscles)
        self.activations = act[:, [labels.index(m) for m in muscles]]
        self.forces = force[:, [flabels.index(m) for m in muscles]]

    def strengths(self):
        """The force per unit activation OpenSim used, frames x muscles (N):
        force / activation (with physiology,
        calcInextensibleTendonActiveFiberForce at activation 1, else the
        maximal isometric force)."""
        return self.forces / self.activations
