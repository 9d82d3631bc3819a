"""The converter's one error type, and messages that name the nearest names."""

import difflib


class ConversionError(Exception):
    """A model, motion or option that cannot be converted; the message says why."""


def unknown(what, name, existing):
    """A ConversionError for a name that is not among ``existing``, naming the
    nearest existing names (difflib's ratio >= 0.5), or all of them when few."""
    existing = list(existing)
    near = difflib.get_close_matches(name, existing, n=5, cutoff=0.5)
    if near:
        hint = "nearest: " + ", ".join(near)
    elif len(existing) <= 30:
        hint = "it has: " + ", ".join(existing)
    else:
        hint = f"it has {len(existing)}, none close"
    return ConversionError(f"unknown {what} {name!r} ({hint})")
