"""``musclefeas-opensim``: OpenSim models and motions as the service's JSON,
and a motion's joint moments by OpenSim's inverse dynamics.

Exit status 0 with the output on stdout (or in ``--output``) and the
converter's warnings on stderr, 2 with a message on stderr and nothing
written. OpenSim's own log goes to stderr, so stdout holds only the output.
"""

import argparse
import json
import os
import sys
import tempfile

from .errors import ConversionError


def names(text):
    """A comma-separated list of non-empty names."""
    out = [x.strip() for x in text.split(",")]
    if not all(out):
        raise argparse.ArgumentTypeError(f"empty name in {text!r}")
    return out


def numbers(text):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers x,y,z, found {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers x,y,z, found {text!r}")
    return v


def posture(text):
    """c1=v1,c2=v2,... as {name: value}."""
    out = {}
    for item in text.split(","):
        k, eq, v = item.partition("=")
        if not eq or not k.strip():
            raise argparse.ArgumentTypeError(f"expected coordinate=value, found {item!r}")
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{k.strip()}: expected a number, found {v!r}") from None
    return out


def muscles(text):
    return text if text in ("auto", "all") else names(text)


def positive(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, found {text!r}")
    return v


def moment_arm_options(p):
    """--moment-arms and --moment-arm-tolerance (model and motion)."""
    p.add_argument(
        "--moment-arms",
        default="opensim",
        choices=["opensim", "path"],
        help="opensim: Muscle.computeMomentArm (the generalised force a unit tension applies, "
        "as in OpenSim's simulations); path: -dL/dq of the path length (what fibre velocities "
        "integrate)",
    )
    p.add_argument(
        "--moment-arm-tolerance",
        type=positive,
        default=1e-4,
        help="m: report muscle-dof pairs whose two moment arms differ by more (default 1e-4)",
    )


def parser():
    p = argparse.ArgumentParser(
        prog="musclefeas-opensim",
        description="Convert an OpenSim model (.osim) at a posture, or an OpenSim motion (.mot), "
        "into musclefeas JSON, with every geometric quantity computed by OpenSim.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("model", help="a model file (FORMAT.md) at one posture")
    m.add_argument("osim")
    m.add_argument("--dofs", type=names, required=True, help="coordinates, in order: c1,c2,...")
    m.add_argument("--endpoint", required=True, help="body carrying the endpoint")
    m.add_argument(
        "--station",
        type=numbers,
        default=[0.0, 0.0, 0.0],
        help="endpoint point in the body's frame, m (default: the body's origin)",
    )
    m.add_argument(
        "--posture",
        type=posture,
        default={},
        help="c1=v1,...: degrees (rotational) or metres (translational); "
        "coordinates not named keep the model's defaults",
    )
    m.add_argument(
        "--muscles", type=muscles, default="auto", help="auto (|moment arm| > 1e-5 m about a dof), all, or m1,m2,..."
    )
    m.add_argument(
        "--force-scale",
        default="one",
        choices=["one", "pennation"],
        help="one: 1; pennation: cos of the pennation angle at the posture",
    )
    moment_arm_options(m)
    m.add_argument("--name")
    m.add_argument("-o", "--output", help="write here instead of stdout")
    t = sub.add_parser("motion", help="a motion file with per-frame moment arms and lengths")
    t.add_argument("osim")
    t.add_argument("mot")
    t.add_argument("--dofs", type=names, required=True)
    t.add_argument(
        "--muscles",
        type=muscles,
        default="auto",
        help="auto (|moment arm| > 1e-5 m about a dof at some frame), all, or m1,m2,...",
    )
    t.add_argument("--endpoint", help="body carrying the endpoint: write each frame's endpoint Jacobian")
    t.add_argument(
        "--station",
        type=numbers,
        default=[0.0, 0.0, 0.0],
        help="endpoint point in the body's frame, m (default: the body's origin)",
    )
    t.add_argument(
        "--strengths",
        default="isometric",
        choices=["isometric", "physiology"],
        help="isometric: the model's constant strengths; physiology: per frame, each muscle's "
        "force scale and passive force at fibre-tendon equilibrium (activation 1, speeds zero)",
    )
    moment_arm_options(t)
    t.add_argument("--name")
    t.add_argument("-o", "--output")
    d = sub.add_parser("torques", help="a motion's joint moments by OpenSim's InverseDynamicsTool (.sto)")
    d.add_argument("osim")
    d.add_argument("mot")
    d.add_argument("--external-loads", help="an OpenSim ExternalLoads XML file (e.g. ground reactions)")
    d.add_argument(
        "--lowpass-hz", type=positive, help="low-pass filter the coordinates at this frequency (default: not filtered)"
    )
    d.add_argument("-o", "--output")
    return p


def run(args):
    """The output: a JSON document (dict) or, for ``torques``, text."""
    from .dynamics import inverse_dynamics
    from .model import convert_model, load
    from .motion import convert_motion

    om = load(args.osim)
    if args.command == "model":
        return convert_model(
            om,
            args.dofs,
            args.endpoint,
            args.station,
            args.posture,
            args.muscles,
            args.name,
            args.force_scale,
            args.moment_arms,
            args.moment_arm_tolerance,
        )
    if args.command == "motion":
        return convert_motion(
            om,
            args.mot,
            args.dofs,
            args.muscles,
            args.name,
            args.endpoint,
            args.station,
            args.strengths,
            args.moment_arms,
            args.moment_arm_tolerance,
        )
    return inverse_dynamics(om, args.mot, args.external_loads, args.lowpass_hz)


def write(text, output):
    """Writes ``text`` to ``output`` atomically (a temporary file renamed), or to stdout."""
    if output is None:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    d = os.path.dirname(os.path.abspath(output))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".musclefeas-")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, output)
    except BaseException:
        os.unlink(tmp)
        raise


def main(argv=None):
    args = parser().parse_args(argv)
    # OpenSim logs to the process's stdout: point it at stderr while it works.
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        doc = run(args)
    except ConversionError as e:
        print(f"musclefeas-opensim: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:  # OpenSim's own exceptions
        print(f"musclefeas-opensim: error: OpenSim: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"musclefeas-opensim: error: {e} (install the extra: pip install 'musclefeas[opensim]')", file=sys.stderr)
        return 2
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
    if isinstance(doc, dict):
        for w in doc.get("conversion", {}).get("warnings", []):
            print(f"musclefeas-opensim: warning: {w}", file=sys.stderr)
        text = json.dumps(doc, indent=1) + "\n"
    else:
        text = doc
    try:
        write(text, args.output)
    except OSError as e:
        print(f"musclefeas-opensim: error: cannot write {args.output}: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
