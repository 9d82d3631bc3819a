"""Operation coverage of a schemathesis run: which operations of the spec got a
2xx answer, from the runs' HAR reports. Prints `answered 2xx: X/Y operations`
and every operation with the statuses it got.

Usage: python3 .ci/coverage.py SPEC.json RUN.har [MORE.har ...]"""

import json
import re
import sys
from urllib.parse import urlparse

METHODS = ("get", "put", "post", "delete", "patch")


def operations(spec):
    """(method, path template, regex) of every operation of the spec."""
    ops = []
    for path, item in spec["paths"].items():
        pattern = "^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(path)) + "$"
        for method in METHODS:
            if method in item:
                ops.append((method.upper(), path, re.compile(pattern)))
    return ops


def main():
    spec = json.load(open(sys.argv[1]))
    entries = [e for path in sys.argv[2:] for e in json.load(open(path))["log"]["entries"]]
    ops = operations(spec)
    answered = {}
    for entry in entries:
        method = entry["request"]["method"].upper()
        path = urlparse(entry["request"]["url"]).path
        status = entry["response"]["status"]
        for m, template, rx in ops:
            if m == method and rx.match(path):
                key = (m, template)
                answered.setdefault(key, set()).add(status)
                break
    ok = [(m, t) for m, t, _ in ops if any(200 <= s < 300 for s in answered.get((m, t), ()))]
    print(f"== coverage: answered 2xx: {len(ok)}/{len(ops)} operations")
    for m, t, _ in ops:
        seen = sorted(answered.get((m, t), ()))
        mark = "ok " if (m, t) in ok else "NO "
        print(f"   {mark} {m:6} {t}  statuses {seen}")


if __name__ == "__main__":
    main()
