#!/usr/bin/env python3
"""Checks that the file-level import graph of each crate of the workspace has
no cycle: the service's src/ and the engines' crates/engines/src/ (the engines
cannot name the service's items, so no cycle can pass between the two).

Nodes are the source files of the library as it builds for use (src/main.rs,
the binary, is left out, and so is code compiled only for tests: an item
under `#[cfg(test)]` and the files of such modules, as `cargo modules`
leaves them out by default); an edge a -> b means file a names an item of file b, by a `use` line or
an inline path (`crate::x::y`, `super::z`, `self::w`, or a path through a
module name that a `use` line brought into scope). A `mod x;` declaration is
not an edge: a parent declaring its children does not use them. A path
resolves to the deepest file of its module prefix (so a re-export in a
mod.rs is an edge to that mod.rs, and from it to the re-exported file).

Prints the strongly connected components of more than one file, and each
file's line count when --sizes is given; exits 1 if there is a cycle.
"""
import os
import re
import sys

REPO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
# Each crate's source folder and the names its own paths start with.
CRATES = [
    ("src", ("crate", "musclefeas")),
    (os.path.join("crates", "engines", "src"), ("crate", "musclefeas_engines")),
]
# The crate under analysis (set by main for each of CRATES).
ROOT = os.path.join(REPO, "src")
SELF = CRATES[0][1]


def module_of(path):
    """The module path (list of names) of a source file."""
    rel = os.path.relpath(path, ROOT)[:-3].split(os.sep)
    if rel[-1] in ("mod", "lib"):
        rel = rel[:-1]
    return rel


def file_of(module):
    """The file of a module path, or None."""
    if not module:
        return os.path.join(ROOT, "lib.rs")
    base = os.path.join(ROOT, *module)
    for cand in (base + ".rs", os.path.join(base, "mod.rs")):
        if os.path.isfile(cand):
            return cand
    return None


def strip(text):
    """Source without comments and string literals (so paths in docs are not edges)."""
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    # A raw string starts at an `r` that ends no identifier (`"lower"` holds `r"`).
    text = re.sub(r'(?<![\w])b?r(#*)"(?:.|\n)*?"\1', '""', text)
    # (a backslash may escape the line break of a continued string)
    text = re.sub(r'"(?:\\[\s\S]|[^"\\])*"', '""', text)
    # A visibility path (`pub(in crate::a::b)`) names who may see an item, not what it uses.
    text = re.sub(r"pub\s*\(\s*in\s+[^)]*\)", "pub", text)
    return text


def without_tests(text):
    """`text` without the items under `#[cfg(test)]`, and the names of the
    modules it declares only for tests."""
    out, test_mods, i = [], [], 0
    while True:
        j = text.find("#[cfg(test)]", i)
        if j < 0:
            out.append(text[i:])
            return "".join(out), test_mods
        out.append(text[i:j])
        k = j + len("#[cfg(test)]")
        m = re.match(r"\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+(\w+)\s*;", text[k:])
        if m:
            test_mods.append(m.group(1))
            i = k + m.end()
            continue
        # The item: through its matching brace, or its `;` / `,` if it has none.
        depth, q = 0, k
        while q < len(text):
            c = text[q]
            if c == "{":
                depth += 1
            elif c == "}":
                depth -= 1
                if depth == 0:
                    q += 1
                    break
            elif c in ";," and depth == 0:
                q += 1
                break
            q += 1
        i = q


def expand(tree):
    """Paths of a use tree: `a::{b, c::{d, e}}` -> a::b, a::c::d, a::c::e."""
    tree = tree.strip()
    depth, i = 0, 0
    for i, ch in enumerate(tree):
        if ch == "{":
            if depth == 0:
                prefix = tree[:i].rstrip(":").strip()
                inner = tree[i + 1 : tree.rindex("}")]
                parts, d, start = [], 0, 0
                for j, c in enumerate(inner):
                    if c == "{":
                        d += 1
                    elif c == "}":
                        d -= 1
                    elif c == "," and d == 0:
                        parts.append(inner[start:j])
                        start = j + 1
                parts.append(inner[start:])
                out = []
                for p in parts:
                    p = p.strip()
                    if not p:
                        continue
                    for sub in expand(p):
                        out.append(prefix if sub == "self" else (prefix + "::" + sub if prefix else sub))
                return out
            depth += 1
    return [re.sub(r"\s+as\s+\w+$", "", tree)]


def resolve(module, path, aliases, top):
    """The absolute module path a path starts from, or None when external."""
    segs = [s for s in path.split("::") if s]
    if not segs:
        return None
    if segs[0] in SELF:
        return segs[1:]
    if segs[0] == "self":
        return module + segs[1:]
    if segs[0] == "super":
        base = list(module)
        while segs and segs[0] == "super":
            base = base[:-1]
            segs = segs[1:]
        return base + segs
    if segs[0] in aliases:
        return aliases[segs[0]] + segs[1:]
    if segs[0] in top and not module:
        return segs
    # A child module of this one named without `self::`.
    if file_of(module + segs[:1]):
        return module + segs
    return None


def deepest(abs_path):
    for k in range(len(abs_path), -1, -1):
        f = file_of(abs_path[:k])
        if f:
            return f
    return None


def inline_modules(module, text):
    """(module path, text) of the file's top level and of each inline
    `mod name { ... }` in it, the nested text cut out of its parent's, so a
    `super::` inside an inline module resolves from that module."""
    m = re.search(r"\bmod\s+(\w+)\s*\{", text)
    if not m:
        return [(module, text)]
    depth, q = 0, m.end() - 1
    while q < len(text):
        if text[q] == "{":
            depth += 1
        elif text[q] == "}":
            depth -= 1
            if depth == 0:
                break
        q += 1
    inner = inline_modules(module + [m.group(1)], text[m.end() : q])
    return inline_modules(module, text[: m.start()] + text[q + 1 :]) + inner


def edges_of(path, top):
    text, _ = without_tests(strip(open(path, encoding="utf-8").read()))
    out = set()
    for module, part in inline_modules(module_of(path), text):
        out |= edges_in(module, part, top)
    out.discard(path)
    return out


def edges_in(module, text, top):
    out = set()
    aliases = {}
    for m in re.finditer(r"\buse\s+([^;]+);", text):
        for p in expand(m.group(1)):
            name = p.split("::")[-1]
            abs_path = resolve(module, p, aliases, top)
            if abs_path is None:
                continue
            if file_of(abs_path):
                aliases[name] = abs_path
            f = deepest(abs_path)
            if f:
                out.add(f)
    for m in re.finditer(r"\b((?:crate|super|self|musclefeas|[a-z_][a-z0-9_]*)(?:::[A-Za-z_][A-Za-z0-9_]*)+)", text):
        p = m.group(1)
        first = p.split("::")[0]
        if (
            first not in ("super", "self") + SELF
            and first not in aliases
            and not file_of(module + [first])
        ):
            continue
        abs_path = resolve(module, p, aliases, top)
        if abs_path is None:
            continue
        f = deepest(abs_path)
        if f:
            out.add(f)
    return out


def sccs(graph):
    index, low, stack, on, comps = {}, {}, [], set(), []
    counter = [0]
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            comps.append(comp)

    for v in graph:
        if v not in index:
            visit(v)
    return comps


def main():
    global ROOT, SELF
    status = 0
    for folder, names in CRATES:
        ROOT, SELF = os.path.join(REPO, folder), names
        status |= check_crate()
    return status


def check_crate():
    """Prints the cycles of the crate at ROOT (and its sizes); 1 if it has any."""
    files = []
    for d, _, names in os.walk(ROOT):
        for n in names:
            if n.endswith(".rs") and not (d == ROOT and n == "main.rs"):
                files.append(os.path.join(d, n))
    # Files of modules declared only for tests (and their children) are left out.
    test_only = set()
    for f in files:
        _, mods = without_tests(strip(open(f, encoding="utf-8").read()))
        for name in mods:
            t = file_of(module_of(f) + [name])
            if t:
                test_only.add(os.path.dirname(t) if t.endswith("mod.rs") else t[:-3])
                test_only.add(t)
    files = [f for f in files if f not in test_only and not any(f.startswith(d + os.sep) for d in test_only)]
    top = {module_of(f)[0] for f in files if module_of(f)}
    graph = {f: {g for g in edges_of(f, top) if g in files} for f in files}
    rel = lambda f: os.path.relpath(f, REPO)
    cycles = [c for c in sccs(graph) if len(c) > 1]
    for c in sorted(cycles, key=len, reverse=True):
        print(f"cycle of {len(c)} files:")
        cs = set(c)
        for f in sorted(c):
            print(f"  {rel(f)} -> {', '.join(sorted(rel(g) for g in graph[f] if g in cs))}")
    if "--sizes" in sys.argv:
        sizes = sorted(((sum(1 for _ in open(f)), rel(f)) for f in files), reverse=True)
        for n, f in sizes[:10]:
            print(f"{n:6} {f}")
    print(f"{rel(ROOT)}: {len(files)} files, {sum(len(v) for v in graph.values())} edges, {len(cycles)} cycles")
    return 1 if cycles else 0


if __name__ == "__main__":
    sys.exit(main())
