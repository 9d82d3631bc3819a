"""Muscle paths as the model defines them: their points (conditional and
moving ones, which make lengths jump or move with a coordinate), their end
bodies, and the muscles that are variants of one another (two paths of one
muscle, e.g. before and after a tendon transfer)."""

import math
import re

import opensim

#: Distance (m) within which two path points on the same frame coincide.
SAME_POINT = 1e-3

#: Separators of a muscle name's stem: ``ECU_pre-surgery`` has the stem ``ECU``.
_STEM = re.compile(r"[^_\-. ]+")


def path_points(om, muscle):
    """(frame name, (x, y, z) in m, kind) of each point of the muscle's path as
    defined (every point, active or not, at the current posture); kind is
    ``fixed``, ``conditional`` or ``moving``."""
    ps = om.muscle[muscle].getGeometryPath().getPathPointSet()
    out = []
    for i in range(ps.getSize()):
        p = ps.get(i)
        loc = p.getLocation(om.state)
        out.append((p.getParentFrame().getName(), (loc.get(0), loc.get(1), loc.get(2)), point_kind(p)))
    return out


def point_kind(p):
    if opensim.ConditionalPathPoint.safeDownCast(p) is not None:
        return "conditional"
    if opensim.MovingPathPoint.safeDownCast(p) is not None:
        return "moving"
    return "fixed"


def variable_points(om, muscles):
    """{muscle: [{"point", "kind"}]} of the muscles with conditional or moving
    path points (the `conversion` report's ``variable_path_points``)."""
    out = {}
    for m in muscles:
        ps = om.muscle[m].getGeometryPath().getPathPointSet()
        pts = [{"point": ps.get(i).getName(), "kind": point_kind(ps.get(i))} for i in range(ps.getSize())]
        pts = [p for p in pts if p["kind"] != "fixed"]
        if pts:
            out[m] = pts
    return out


def stem(name):
    """The leading part of a muscle name before its first ``_``, ``-``, ``.``
    or space."""
    found = _STEM.match(name)
    return found.group(0) if found else name


def shared_points(a, b):
    """How many points of path ``a`` coincide with a point of path ``b`` (same
    frame, within SAME_POINT)."""
    return sum(any(fa == fb and math.dist(pa, pb) <= SAME_POINT for fb, pb, _ in b) for fa, pa, _ in a)


def alike(a, b):
    """Whether two paths share both end bodies (frames of the first and last
    points) and most points: more than half of the shorter path's."""
    if not a or not b or (a[0][0], a[-1][0]) != (b[0][0], b[-1][0]):
        return False
    return 2 * shared_points(a, b) > min(len(a), len(b))


def variant_groups(om, muscles):
    """Groups (lists in model order, 2 or more) of muscles whose paths are
    alike (see ``alike``), each with whether all share a name stem: a group
    with a common stem is one muscle's variants; one without is only alike."""
    paths = {m: path_points(om, m) for m in muscles}
    groups = []
    placed = set()
    for i, a in enumerate(muscles):
        if a in placed:
            continue
        group = [a] + [b for b in muscles[i + 1 :] if b not in placed and alike(paths[a], paths[b])]
        if len(group) > 1:
            placed.update(group)
            groups.append((group, len({stem(m) for m in group}) == 1))
    return groups
