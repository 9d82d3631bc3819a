"""Edited copies of the real OpenSim models, written to a test's temporary
directory: a muscle switched off, actuators that are not muscles, a variant
of a muscle, a clamped coordinate. Each edit is a text substitution checked
to have happened. Also small models and motions built for the tests: a
pendulum, .mot files."""

import pathlib

import opensim


def replace_once(text, old, new):
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times"
    return text.replace(old, new)


def block(text, tag, name):
    """(start, end) of the element ``<tag name="name">...</tag>``."""
    start = text.index(f'<{tag} name="{name}">')
    end = text.index(f"</{tag}>", start) + len(f"</{tag}>")
    return start, end


def in_block(text, tag, name, old, new):
    """``text`` with ``old`` replaced by ``new`` (once) inside one element."""
    start, end = block(text, tag, name)
    return text[:start] + replace_once(text[start:end], old, new) + text[end:]


def disable(text, muscle):
    return in_block(
        text, "Thelen2003Muscle", muscle, "<appliesForce>true</appliesForce>", "<appliesForce>false</appliesForce>"
    )


def set_clamped(text, coordinate, clamped):
    old, new = ("false", "true") if clamped else ("true", "false")
    return in_block(text, "Coordinate", coordinate, f"<clamped>{old}</clamped>", f"<clamped>{new}</clamped>")


def add_forces(text, xml):
    """Appends force elements to the model's ForceSet."""
    at = text.index("<ForceSet")
    at = text.index("<objects>", at) + len("<objects>")
    return text[:at] + xml + text[at:]


def coordinate_actuator(name, coordinate):
    return (
        f'<CoordinateActuator name="{name}"><coordinate>{coordinate}</coordinate>'
        f"<optimal_force>100</optimal_force></CoordinateActuator>"
    )


def path_actuator(name, first, second):
    """A PathActuator between two (frame, "x y z") points."""
    pts = "".join(
        f'<PathPoint name="{name}-P{i}"><socket_parent_frame>/bodyset/{f}</socket_parent_frame>'
        f"<location>{loc}</location></PathPoint>"
        for i, (f, loc) in enumerate((first, second), 1)
    )
    return (
        f'<PathActuator name="{name}"><GeometryPath name="path"><PathPointSet><objects>{pts}'
        f"</objects></PathPointSet></GeometryPath><optimal_force>100</optimal_force></PathActuator>"
    )


def variant(text, muscle, new_name, point, location):
    """A copy of ``muscle`` named ``new_name`` (its path points renamed) with
    path point ``point`` of the copy moved to ``location`` ("x y z")."""
    start, end = block(text, "Thelen2003Muscle", muscle)
    copy = text[start:end].replace(f'name="{muscle}', f'name="{new_name}')
    p0 = copy.index(f'name="{new_name}-{point}"')
    a = copy.index("<location>", p0) + len("<location>")
    b = copy.index("</location>", a)
    copy = copy[:a] + location + copy[b:]
    return text[:end] + copy + text[end:]


def write(tmp_path, text, name):
    path = pathlib.Path(tmp_path) / name
    path.write_text(text)
    return str(path)


def mot(tmp_path, name, labels, rows, in_degrees=True):
    """An OpenSim .mot file with columns ``time`` + labels."""
    head = [
        name,
        "version=1",
        f"nRows={len(rows)}",
        f"nColumns={len(labels) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        "endheader",
        "\t".join(["time", *labels]),
    ]
    body = ["\t".join(f"{x:.10g}" for x in row) for row in rows]
    path = pathlib.Path(tmp_path) / f"{name}.mot"
    path.write_text("\n".join(head + body) + "\n")
    return str(path)


def pendulum(tmp_path, mass=2.0, length=0.5, inertia=0.01):
    """One body on a pin joint about z, its centre of mass ``length`` below the
    pin, gravity -9.80665 y: tau = (I + m l^2) q'' + m g l sin q."""
    model = opensim.Model()
    model.setName("pendulum")
    model.setGravity(opensim.Vec3(0, -9.80665, 0))
    body = opensim.Body("bob", mass, opensim.Vec3(0, -length, 0), opensim.Inertia(inertia, inertia, inertia))
    joint = opensim.PinJoint(
        "pin", model.getGround(), opensim.Vec3(0), opensim.Vec3(0), body, opensim.Vec3(0), opensim.Vec3(0)
    )
    joint.updCoordinate().setName("swing")
    model.addBody(body)
    model.addJoint(joint)
    model.finalizeConnections()
    path = str(pathlib.Path(tmp_path) / "pendulum.osim")
    model.printToXML(path)
    return path, (mass, length, inertia)
