"""Reference computations for the tests, through OpenSim's own API on a model
instance of their own (not the converter's code): postures set with
Coordinate.setValue and constraints solved by OpenSim's assembler, positions,
orientations and path lengths read back."""

import numpy as np
import opensim


class Reference:
    def __init__(self, path):
        opensim.Logger.setLevelString("Error")
        self.model = opensim.Model(path)
        self.model.set_assembly_accuracy(1e-14)
        self.state = self.model.initSystem()
        self.cs = self.model.getCoordinateSet()

    def pose(self, values):
        """values: {coordinate: rad or m}; others at defaults; constraints assembled."""
        s = self.state
        for i in range(self.cs.getSize()):
            c = self.cs.get(i)
            c.setValue(s, values.get(c.getName(), c.getDefaultValue()), False)
        if self.model.getConstraintSet().getSize():
            self.model.assemble(s)
        self.model.realizePosition(s)

    def station(self, body, p):
        b = self.model.getBodySet().get(body)
        return b.findStationLocationInGround(self.state, opensim.Vec3(*p)).to_numpy()

    def rotation(self, body):
        m = self.model.getBodySet().get(body).getTransformInGround(self.state).R().asMat33()
        return np.array([[m.get(i, j) for j in range(3)] for i in range(3)])

    def length(self, muscle):
        return self.model.getMuscles().get(muscle).getLength(self.state)

    def moment_arm(self, muscle, coord):
        return self.model.getMuscles().get(muscle).computeMomentArm(self.state, self.cs.get(coord))
