"""What a careful OpenSim user checks in a model before trusting its numbers,
and the `conversion` report (FORMAT.md) that records it: muscles switched
off, actuators that are not muscles, variants of one muscle, joints a muscle
crosses that are not dofs, conditional and moving path points, coordinates
beyond their range, computeMomentArm against -dL/dq, and, in motions, the
intervals where a length jumps beyond what its moment arms explain."""

import math

from .errors import ConversionError
from .paths import variable_points, variant_groups

#: |computeMomentArm - (-dL/dq)| (m, or dimensionless for a translational
#: dof) above which a muscle-dof pair is reported as a disagreement.
MOMENT_ARM_TOLERANCE = 1e-4

#: |L_k+1 - L_k - (-r dq)| (m) above which an interval of a motion is a path
#: switch (r the mean of the two frames' -dL/dq); the service's fibre-velocity
#: result uses the same 0.1 mm.
PATH_SWITCH_TOLERANCE = 1e-4

#: |moment arm| (m, or dimensionless) above which a muscle crosses a coordinate.
CROSSING = 1e-5

#: The ``--moment-arms`` choices.
MOMENT_ARM_SOURCES = ("opensim", "path")


class Report:
    """The `conversion` report being built, with its warnings (which the
    command line prints on stderr)."""

    def __init__(self, moment_arms, tolerance):
        if moment_arms not in MOMENT_ARM_SOURCES:
            raise ConversionError(f"--moment-arms must be one of {', '.join(MOMENT_ARM_SOURCES)}, not {moment_arms!r}")
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ConversionError(f"--moment-arm-tolerance must be a number > 0 (m), not {tolerance}")
        self.moment_arms = moment_arms
        self.tolerance = tolerance
        self.disagreements = []
        self.excluded = {}
        self.variants = []
        self.uncovered = {}
        self.variable = {}
        self.out_of_range = []
        self.switches = None
        self.warnings = []

    def warn(self, text):
        self.warnings.append(text)

    def as_dict(self):
        out = {
            "moment_arms": self.moment_arms,
            "moment_arm_tolerance": self.tolerance,
            "moment_arm_disagreements": self.disagreements,
            "excluded": self.excluded,
            "variants": self.variants,
            "uncovered": self.uncovered,
            "variable_path_points": self.variable,
            "out_of_range": self.out_of_range,
            "warnings": self.warnings,
        }
        if self.switches is not None:
            out["path_switches"] = self.switches
            out["path_switch_tolerance"] = PATH_SWITCH_TOLERANCE
        return out


def names_list(names, most=8):
    """``a, b, c`` or ``a, b, ... (12 in all)``."""
    names = list(names)
    if len(names) <= most:
        return ", ".join(names)
    return ", ".join(names[:most]) + f", ... ({len(names)} in all)"


def select(om, spec, report):
    """The muscles ``spec`` allows, in model order or as listed: for ``auto``
    and ``all`` every muscle that applies force, one of each group of variants;
    for a list, the named muscles (each checked: a disabled muscle, a
    non-muscle force or a repeated name is an error). Records in ``report``
    the forces left out (with why) and the groups of alike paths."""
    for name in om.force:
        if name in om.muscle:
            if not om.applies_force(name):
                report.excluded[name] = "disabled in the model (appliesForce is false)"
        elif om.is_actuator(name):
            report.excluded[name] = f"a {om.force_class(name)}, not a muscle"
        else:
            report.excluded[name] = f"a {om.force_class(name)} (a passive force), not an actuator"
    if spec in ("auto", "all"):
        pool = [m.getName() for m in om.muscles if om.applies_force(m.getName())]
    else:
        pool = list(spec)
        if not pool:
            raise ConversionError("--muscles names no muscle")
        for n in pool:
            om.check_muscle(n)
        if len(set(pool)) != len(pool):
            raise ConversionError("a muscle is named twice in --muscles")
    named = spec not in ("auto", "all")
    for group, same_stem in variant_groups(om, pool):
        if same_stem and not named:
            kept = [group[0]]
            for other in group[1:]:
                report.excluded[other] = (
                    f"a variant of {group[0]} (the same end bodies and name stem, most path "
                    f"points shared); {group[0]} is kept"
                )
            report.warn(f"variants of one muscle: {names_list(group)}; kept {group[0]} only")
        else:
            kept = list(group)
            why = (
                "variants of one muscle (same end bodies, name stem, most path points)"
                if same_stem
                else "paths alike (same end bodies, most path points shared)"
            )
            report.warn(f"{why}: {names_list(group)}; all kept, so they may count twice")
        report.variants.append({"muscles": group, "kept": kept})
    dropped = {m for m in report.excluded}
    left = [m for m in pool if m not in dropped]
    switched_off = [m for m, why in report.excluded.items() if why.startswith("disabled")]
    if switched_off:
        report.warn(f"muscles switched off in the model, left out: {names_list(switched_off)}")
    others = [m for m in report.excluded if m not in om.muscle]
    if others:
        report.warn(f"forces that are not muscles, left out: {names_list(others)}")
    return left


def record_paths(om, muscles, report):
    """Records the muscles with conditional or moving path points, and warns."""
    report.variable = variable_points(om, muscles)
    if report.variable:
        report.warn(
            f"muscles with conditional or moving path points (their lengths jump or move "
            f"with a coordinate): {names_list(report.variable)}"
        )


def crossings(om, muscles, dofs):
    """{muscle: set of coordinates}: free coordinates other than ``dofs`` that
    each muscle has |moment arm| > CROSSING about, at the current posture."""
    others = [c.getName() for c in om.coordinates if om.free(c.getName()) and c.getName() not in dofs]
    out = {}
    if not others:
        return out
    rates = om.lengthening_rates(others, muscles)
    for i, c in enumerate(others):
        for j, m in enumerate(muscles):
            if abs(rates[i][j]) > CROSSING:
                out.setdefault(m, set()).add(c)
    om.rest()
    return out


def record_uncovered(om, muscles, found, report):
    """Records ``found`` ({muscle: coordinates}, e.g. the union over frames of
    ``crossings``) in the model's coordinate order, and warns."""
    order = {c.getName(): i for i, c in enumerate(om.coordinates)}
    report.uncovered = {m: sorted(found[m], key=order.get) for m in muscles if m in found}
    if report.uncovered:
        coords = sorted({c for cs in report.uncovered.values() for c in cs}, key=order.get)
        report.warn(
            f"{len(report.uncovered)} of {len(muscles)} muscles also cross coordinates that are not "
            f"dofs ({names_list(coords)}): the analysis does not see the moments they put there"
        )


def check_ranges(om, values, report, frames=None):
    """Refuses clamped coordinates beyond their range (OpenSim would move
    them to the range's end), records and warns about unclamped ones.
    ``values``: {coordinate: rad or m} of one posture, or with ``frames`` one
    such dict per frame."""
    postures = values if frames is not None else [values]
    hits = {}
    for k, q in enumerate(postures):
        for name, v, rng, clamped in om.out_of_range(q):
            hits.setdefault(name, ([], [], rng, clamped))
            hits[name][0].append(k)
            hits[name][1].append(v)
    user = lambda name, v: math.degrees(v) if om.kind(name) == "rotational" else v  # noqa: E731
    for name, (ks, vs, (lo, hi), clamped) in hits.items():
        span = f"[{user(name, lo):g}, {user(name, hi):g}]"
        where = f" at {len(ks)} frame(s) from {ks[0]}" if frames is not None else ""
        if clamped:
            raise ConversionError(
                f"coordinate {name!r} is {user(name, vs[0]):g}{where}, beyond its range {span}, and "
                f"clamped: OpenSim would move it to the range's end. Give a value in the range, or "
                f"unclamp the coordinate in the model"
            )
        entry = {"coordinate": name, "range": [user(name, lo), user(name, hi)]}
        if frames is not None:
            entry.update(frames=ks, value=[user(name, v) for v in vs])
        else:
            entry["value"] = user(name, vs[0])
        report.out_of_range.append(entry)
        report.warn(f"coordinate {name} is beyond its range {span}{where} (not clamped: used as given)")


def disagreements(dofs, muscles, cma, path, tolerance):
    """(dof index, muscle index) of the pairs where computeMomentArm ``cma`` and
    -dL/dq ``path`` (len(dofs) x len(muscles)) differ by more than ``tolerance``."""
    return [(i, j) for i in range(len(dofs)) for j in range(len(muscles)) if abs(cma[i][j] - path[i][j]) > tolerance]


def record_model_disagreements(dofs, muscles, cma, path, report):
    pairs = disagreements(dofs, muscles, cma, path, report.tolerance)
    report.disagreements = [
        {"muscle": muscles[j], "dof": dofs[i], "compute_moment_arm": cma[i][j], "path_derivative": path[i][j]}
        for i, j in pairs
    ]
    warn_disagreements(report, [(muscles[j], dofs[i], cma[i][j], path[i][j]) for i, j in pairs])


def record_motion_disagreements(dofs, muscles, cma, path, report):
    """``cma``, ``path``: one len(dofs) x len(muscles) matrix per frame."""
    found = {}
    for k, (c, p) in enumerate(zip(cma, path)):
        for i, j in disagreements(dofs, muscles, c, p, report.tolerance):
            e = found.setdefault(
                (i, j),
                {"muscle": muscles[j], "dof": dofs[i], "frames": [], "compute_moment_arm": [], "path_derivative": []},
            )
            e["frames"].append(k)
            e["compute_moment_arm"].append(c[i][j])
            e["path_derivative"].append(p[i][j])
    report.disagreements = [found[key] for key in sorted(found)]
    worst = []
    for e in report.disagreements:
        at = max(range(len(e["frames"])), key=lambda n: abs(e["compute_moment_arm"][n] - e["path_derivative"][n]))
        worst.append((e["muscle"], e["dof"], e["compute_moment_arm"][at], e["path_derivative"][at]))
    warn_disagreements(report, worst)


def warn_disagreements(report, pairs):
    """pairs: (muscle, dof, computeMomentArm, -dL/dq), the worst of each."""
    if not pairs:
        return
    shown = ", ".join(f"{m} about {d} ({a * 1000:.3g} against {b * 1000:.3g} mm)" for m, d, a, b in pairs[:6])
    more = f", ... ({len(pairs)} pairs in all)" if len(pairs) > 6 else ""
    used = "computeMomentArm" if report.moment_arms == "opensim" else "-dL/dq"
    report.warn(
        f"computeMomentArm and -dL/dq of the path length differ by more than "
        f"{report.tolerance * 1000:g} mm: {shown}{more}; the moment arms written are {used} "
        f"(--moment-arms {report.moment_arms})"
    )


def path_switches(muscles, times, dq, lengths, path, report):
    """Records the intervals k where a muscle's length change L_k+1 - L_k
    departs from -(r_k + r_k+1)/2 . dq_k (r = -dL/dq per frame over the
    dofs) by more than PATH_SWITCH_TOLERANCE, and warns. dq: per interval,
    the dofs' changes (rad or m); lengths: per frame, per muscle; path: per
    frame, dofs x muscles."""
    found = []
    for k in range(len(times) - 1):
        for j, m in enumerate(muscles):
            est = -sum(0.5 * (path[k][i][j] + path[k + 1][i][j]) * dq[k][i] for i in range(len(dq[k])))
            dl = lengths[k + 1][j] - lengths[k][j]
            if abs(dl - est) > PATH_SWITCH_TOLERANCE:
                found.append({"muscle": m, "interval": k, "length_change": dl, "moment_arm_estimate": est})
    report.switches = found
    if found:
        by = {}
        for e in found:
            by.setdefault(e["muscle"], []).append(e["interval"])
        shown = "; ".join(
            f"{m} at {names_list(f'{times[k]:.4g}-{times[k + 1]:.4g} s' for k in ks)}" for m, ks in list(by.items())[:6]
        )
        report.warn(
            f"lengths change by more than the moment arms explain (> {PATH_SWITCH_TOLERANCE * 1000:g} mm: "
            f"a path point switching, a wrap surface engaging, or a coordinate that is not a dof "
            f"moving): {shown}{' ...' if len(by) > 6 else ''}; distrust the fibre velocities there"
        )
