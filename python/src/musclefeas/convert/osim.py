"""An OpenSim model at a posture, and the geometric quantities of the service's
model format, each taken from OpenSim's own computation.

Units are OpenSim's internal ones: coordinates in rad (rotational) or m
(translational), rates per s.

Sign of the moment arms. ``Muscle.computeMomentArm(state, q)`` returns
r = -dL/dq (OpenSim's MomentArmSolver: the generalised force on q per unit
tension, by virtual work), L the musculotendon path length, including path
wrapping and coordinates coupled to q by constraints. The model format defines
r_ij = -dl_j/dtheta_i (FORMAT.md), positive when pulling the tendon rotates the
joint counter-clockwise (positively) about its axis: the same sign, so the
values are used as OpenSim gives them.

Two moment arms. computeMomentArm (and the path's lengthening speed per unit
rate, which equals it to rounding) treats the path's points, wrap tangent
points included, as fixed in their bodies. -dL/dq of the path length itself
also sees the tangent points slide over a wrap surface; where OpenSim's
wrapping is not length-minimising the two differ (arm26's biceps long head
by 0.5 mm at shoulder 30 deg). [`OsimModel.path_derivatives`] gives -dL/dq by
central differences of the path length.
"""

import os

import opensim

from .errors import ConversionError, unknown

ROTATIONAL = "rotational"
TRANSLATIONAL = "translational"

#: |dL/dq| (m per unit rate) at or below which a path does not move with a dof.
STILL = 1e-12

#: Step of the central differences of path lengths (rad or m).
FD_STEP = 1e-6

#: |forward - backward difference| (m per unit) above which a path length has
#: a kink within FD_STEP (a conditional path point switching there): smooth
#: paths differ by about FD_STEP * |d2L/dq2|, below 1e-6.
KINK = 1e-4

# Joints whose coordinate rates are not their mobility speeds (quaternion or
# angular-velocity speeds), so that a unit speed is not a unit coordinate rate.
_SPEED_IS_NOT_RATE = ("BallJoint", "FreeJoint", "EllipsoidJoint")


class Coupler:
    """A CoordinateCouplerConstraint: q_dep = scale * f(q_indep...)."""

    def __init__(self, constraint):
        cc = opensim.CoordinateCouplerConstraint.safeDownCast(constraint)
        names = cc.getIndependentCoordinateNames()
        self.name = cc.getName()
        self.independent = [names.get(i) for i in range(names.getSize())]
        self.dependent = cc.getDependentCoordinateName()
        self.function = cc.getFunction()
        self.scale = float(cc.getPropertyByName("scale_factor").toString())

    def value(self, x):
        """q_dep at independent values x."""
        return self.scale * self.function.calcValue(opensim.Vector(list(x)))

    def gradient(self, x):
        """d q_dep / d q_indep,k for each k."""
        v = opensim.Vector(list(x))
        out = []
        for k in range(len(x)):
            d = opensim.StdVectorInt()
            d.push_back(k)
            out.append(self.scale * self.function.calcDerivative(d, v))
        return out


class OsimModel:
    """A loaded OpenSim model with one working state."""

    def __init__(self, path):
        if not os.path.isfile(path):
            raise ConversionError(f"{path}: no such file")
        # Missing bone meshes (.vtp) only warn; keep the log to errors, and out
        # of an opensim.log in the working directory.
        opensim.Logger.setLevelString("Error")
        opensim.Logger.removeFileSink()
        try:
            self.model = opensim.Model(path)
            self.state = self.model.initSystem()
        except Exception as e:  # OpenSim raises RuntimeError with its message
            raise ConversionError(f"OpenSim cannot load {path}: {e}") from None
        self.path = path
        cs = self.model.getCoordinateSet()
        self.coordinates = [cs.get(i) for i in range(cs.getSize())]
        self.coordinate = {c.getName(): c for c in self.coordinates}
        ms = self.model.getMuscles()
        self.muscles = [ms.get(j) for j in range(ms.getSize())]
        self.muscle = {m.getName(): m for m in self.muscles}
        fs = self.model.getForceSet()
        #: Every force of the model by name: muscles, other actuators, passive forces.
        self.force = {fs.get(i).getName(): fs.get(i) for i in range(fs.getSize())}
        bs = self.model.getBodySet()
        self.body = {bs.get(i).getName(): bs.get(i) for i in range(bs.getSize())}
        self.couplers = []
        self.other_constraints = []
        con = self.model.getConstraintSet()
        for i in range(con.getSize()):
            c = con.get(i)
            if not c.isEnforced(self.state):
                continue
            if c.getConcreteClassName() == "CoordinateCouplerConstraint":
                self.couplers.append(Coupler(c))
            else:
                self.other_constraints.append(c.getName())
        self.driven_by = {cp.dependent: cp for cp in self.couplers}

    # Names and kinds -------------------------------------------------------

    def kind(self, name):
        """rotational or translational (OpenSim's motion type); None if coupled."""
        t = self.coordinate[name].getMotionType()
        if t == opensim.Coordinate.Rotational:
            return ROTATIONAL
        if t == opensim.Coordinate.Translational:
            return TRANSLATIONAL
        return None

    def free(self, name):
        """Whether coordinate ``name`` can be set: unlocked and not dependent."""
        c = self.coordinate[name]
        return not c.getLocked(self.state) and name not in self.driven_by

    def check_dof(self, name):
        """Raises ConversionError unless ``name`` can be a dof of the model format."""
        if name not in self.coordinate:
            raise unknown("coordinate", name, self.coordinate)
        c = self.coordinate[name]
        if c.getLocked(self.state):
            raise ConversionError(f"coordinate {name!r} is locked in the model: it cannot move, so it cannot be a dof")
        if name in self.driven_by:
            cp = self.driven_by[name]
            raise ConversionError(
                f"coordinate {name!r} is dependent: constraint {cp.name!r} couples it to "
                f"{', '.join(cp.independent)}; name the independent coordinate(s) instead "
                f"(their moment arms and Jacobian include the coupling)"
            )
        if self.kind(name) is None:
            raise ConversionError(
                f"coordinate {name!r} has OpenSim motion type 'coupled' (it both rotates and "
                f"translates), so it is neither rotational nor translational"
            )
        joint = c.getJoint().getConcreteClassName()
        if joint in _SPEED_IS_NOT_RATE:
            raise ConversionError(
                f"coordinate {name!r} belongs to a {joint}, whose speeds are not coordinate "
                f"rates; only joints with one speed per coordinate (CustomJoint, PinJoint, ...) are supported"
            )

    def check_muscle(self, name):
        """Raises ConversionError unless ``name`` is a muscle that applies force:
        naming what a non-muscle force is, or that the muscle is switched off."""
        if name not in self.muscle:
            if name in self.force:
                raise ConversionError(
                    f"{name!r} is a {self.force_class(name)}, not a muscle: only muscles "
                    f"(with a strength and a path) can be --muscles"
                )
            raise unknown("muscle", name, self.muscle)
        if not self.applies_force(name):
            raise ConversionError(
                f"muscle {name!r} is disabled in the model (appliesForce is false): it applies no "
                f"force, so it cannot be one of --muscles"
            )

    def applies_force(self, name):
        """Whether force ``name`` is switched on (OpenSim's appliesForce)."""
        return bool(self.force[name].appliesForce(self.state))

    def force_class(self, name):
        """OpenSim's class of force ``name``, e.g. CoordinateActuator."""
        return self.force[name].getConcreteClassName()

    def is_actuator(self, name):
        return opensim.Actuator.safeDownCast(self.force[name]) is not None

    def check_body(self, name):
        if name not in self.body:
            raise unknown("body", name, self.body)

    # Posture ---------------------------------------------------------------

    def set_posture(self, values):
        """Sets every free coordinate to ``values[name]`` (rad or m) or else to
        its default value, the dependent coordinates from their couplers, and
        realises positions. Other enforced constraints are assembled by OpenSim
        (which must leave the given values alone)."""
        s = self.state
        for c in self.coordinates:
            name = c.getName()
            if self.free(name):
                c.setValue(s, values.get(name, c.getDefaultValue()), False)
        self._apply_couplers()
        if self.other_constraints:
            self.model.assemble(s)
            for name, v in values.items():
                got = self.coordinate[name].getValue(s)
                if abs(got - v) > 1e-9:
                    raise ConversionError(
                        f"the posture violates the model's constraints "
                        f"({', '.join(self.other_constraints)}): assembling moved {name} "
                        f"from {v} to {got}"
                    )
        self.model.realizePosition(s)

    def _apply_couplers(self):
        for cp in self.couplers:
            x = [self.coordinate[n].getValue(self.state) for n in cp.independent]
            self.coordinate[cp.dependent].setValue(self.state, cp.value(x), False)

    def value(self, name):
        return self.coordinate[name].getValue(self.state)

    def out_of_range(self, values):
        """(coordinate, value, (min, max), clamped) for each of ``values``
        ({name: rad or m}) outside its coordinate's range. OpenSim's setValue
        moves the value of a clamped coordinate to the range's end."""
        out = []
        for name, v in values.items():
            c = self.coordinate[name]
            lo, hi = c.getRangeMin(), c.getRangeMax()
            if v < lo or v > hi:
                out.append((name, v, (lo, hi), bool(c.getClamped(self.state))))
        return out

    def rest(self):
        """Sets every speed to zero (a still posture) and realises velocities."""
        for c in self.coordinates:
            c.setSpeedValue(self.state, 0.0)
        self.model.realizeVelocity(self.state)

    def unit_rate(self, name):
        """Sets the speeds of a unit rate of coordinate ``name`` (every other free
        coordinate still, dependent ones moving with their couplers) and realises
        velocities. Its callers put the model back at rest when done."""
        s = self.state
        for c in self.coordinates:
            c.setSpeedValue(s, 0.0)
        self.coordinate[name].setSpeedValue(s, 1.0)
        for cp in self.couplers:
            x = [self.coordinate[n].getValue(s) for n in cp.independent]
            rates = [1.0 if n == name else 0.0 for n in cp.independent]
            u = sum(g * r for g, r in zip(cp.gradient(x), rates))
            self.coordinate[cp.dependent].setSpeedValue(s, u)
        self.model.realizeVelocity(s)

    # Quantities ------------------------------------------------------------

    def moment_arms(self, dofs, muscles):
        """R (len(dofs) x len(muscles)), m or dimensionless, at the current
        posture: OpenSim's ``Muscle.computeMomentArm`` for every pair whose path
        moves with the dof. A pair whose path lengthening speed per unit rate of
        the dof is at most ``STILL`` (the path does not depend on the dof) takes
        r = -dL/dq from that speed instead, the value computeMomentArm also gives
        (to 1e-12), at a small fraction of its cost."""
        rates = self.lengthening_rates(dofs, muscles)
        coords = [self.coordinate[d] for d in dofs]
        mus = [self.muscle[m] for m in muscles]
        return [
            [m.computeMomentArm(self.state, c) if abs(rate) > STILL else -rate + 0.0 for m, rate in zip(mus, row)]
            for c, row in zip(coords, rates)
        ]

    def path_derivatives(self, dofs, muscles, values):
        """-dL_j/dq_i (len(dofs) x len(muscles)) of the path lengths by central
        differences (step FD_STEP) about the posture ``values`` ({name: rad or
        m}, as set_posture takes it), which it sets again on return. Where the
        length has a kink within the step (a conditional path point switching
        there: the one-sided differences differ by more than KINK) it takes the
        one-sided difference on the side whose active path points are the
        posture's."""
        self.set_posture(values)
        mid = self.lengths(muscles)
        out = []
        for d in dofs:
            at = {**values, d: values.get(d, self.value(d))}
            side = {}
            for sgn in (1, -1):
                self.set_posture({**at, d: at[d] + sgn * FD_STEP})
                side[sgn] = self.lengths(muscles)
            row = [-(u - w) / (2 * FD_STEP) for u, w in zip(side[1], side[-1])]
            kinked = [
                j for j in range(len(muscles)) if abs((side[1][j] - mid[j]) - (mid[j] - side[-1][j])) > KINK * FD_STEP
            ]
            if kinked:
                names = [muscles[j] for j in kinked]
                paths = {}
                for sgn in (0, 1):
                    self.set_posture({**at, d: at[d] + sgn * FD_STEP})
                    paths[sgn] = self.current_paths(names)
                for n, j in enumerate(kinked):
                    up = paths[1][n] == paths[0][n]
                    row[j] = -(side[1][j] - mid[j]) / FD_STEP if up else -(mid[j] - side[-1][j]) / FD_STEP
            out.append(row)
        self.set_posture(values)
        return out

    def lengthening_rates(self, dofs, muscles):
        """dL_j/dq_i (len(dofs) x len(muscles)) from OpenSim's path lengthening
        speed at a unit rate of each dof: -R by virtual work, a cheaper second
        computation used to screen muscles (and, in the tests, as a check)."""
        mus = [self.muscle[m] for m in muscles]
        out = []
        for d in dofs:
            self.unit_rate(d)
            out.append([m.getGeometryPath().getLengtheningSpeed(self.state) for m in mus])
        self.rest()
        return out

    def jacobian(self, dofs, body, station):
        """J (6 x len(dofs)): rows vx vy vz wx wy wz, the linear velocity in
        ground of ``station`` (m, in ``body``'s frame) and the angular velocity
        in ground of ``body``, per unit rate of each dof."""
        b = self.body[body]
        p = opensim.Vec3(*station)
        cols = []
        for d in dofs:
            self.unit_rate(d)
            v = b.findStationVelocityInGround(self.state, p)
            w = b.getAngularVelocityInGround(self.state)
            cols.append([v.get(0), v.get(1), v.get(2), w.get(0), w.get(1), w.get(2)])
        self.rest()
        return [[cols[i][r] for i in range(len(dofs))] for r in range(6)]

    def cos_pennation(self, muscles):
        """cos of each muscle's pennation angle at the current posture, at
        fibre-tendon equilibrium with the model's default activations and every
        speed zero (a speed left from a Jacobian would stretch the fibres)."""
        self.rest()
        self.model.equilibrateMuscles(self.state)
        self.model.realizeVelocity(self.state)
        return [self.muscle[m].getCosPennationAngle(self.state) for m in muscles]

    def physiology(self, muscles):
        """(force scale, passive force, shortest) of each muscle at the current
        posture, at fibre-tendon equilibrium with activation 1 and every speed
        zero: OpenSim's active fibre force along the tendon per unit maximal
        isometric force (the active force-length multiplier times
        cos(pennation), the force-velocity multiplier being 1), the passive
        fibre force along the tendon (N), and whether the fibre is held at its
        shortest length (no equilibrium: the path is too short, and OpenSim
        gives the fibre no active force). Then F0 * scale + passive is the
        tendon force at full activation. Activations are restored after."""
        s = self.state
        mus = [self.muscle[m] for m in muscles]
        saved = [m.getActivation(s) for m in mus]
        self.rest()
        for m in mus:
            m.setActivation(s, 1.0)
        try:
            self.model.equilibrateMuscles(s)
            self.model.realizeDynamics(s)
            out = []
            for m in mus:
                try:
                    f0 = m.getMaxIsometricForce()
                    scale = m.getActiveFiberForceAlongTendon(s) / f0
                    curve = m.getActiveForceLengthMultiplier(s) * m.getCosPennationAngle(s)
                    passive = m.getPassiveFiberForceAlongTendon(s)
                except RuntimeError as e:
                    raise ConversionError(
                        f"OpenSim gives no fibre forces of muscle {m.getName()!r} ({m.getConcreteClassName()}): {e}"
                    ) from None
                out.append((scale, passive, abs(scale - curve) > 1e-6))
            return out
        finally:
            for m, a in zip(mus, saved):
                m.setActivation(s, a)
            self.model.realizeVelocity(s)

    def lengths(self, muscles):
        """Musculotendon path lengths L (m) at the current posture."""
        return [self.muscle[m].getLength(self.state) for m in muscles]

    def current_paths(self, muscles):
        """The names of each path's active points at the current posture (a
        conditional path point drops out of its range)."""
        out = []
        for m in muscles:
            cur = self.muscle[m].getGeometryPath().getCurrentPath(self.state)
            out.append(tuple(cur.get(i).getName() for i in range(cur.getSize())))
        return out
