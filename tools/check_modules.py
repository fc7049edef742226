#!/usr/bin/env python3
"""Checks the workspace's module structure: no two source files import each other's items,
directly or in a circle, and no plugin file (`src/`, tests aside) is over 500 lines.

An edge A -> B means file A names an item that file B defines (through `use`, or a path such
as `crate::line::clock::advance`). A path resolves to the deepest module it names that has a
file; an item re-exported through a parent (`pub use child::X` in a `mod.rs`) is an edge from
the parent to the child. Inline modules (`mod tests { … }`) belong to their file.

Usage: tools/check_modules.py [ROOT]   (exit 1 on a cycle or an oversized file)
"""
import os
import re
import sys

ARGS = [a for a in sys.argv[1:] if not a.startswith("-")]
ROOT = os.path.abspath(ARGS[0] if ARGS else os.path.join(os.path.dirname(__file__), ".."))
MAX_LINES = 500


def crate_roots():
    """(crate name as used in paths, src dir, root file) for every workspace member."""
    roots = [("crate_bevy_voca", os.path.join(ROOT, "src"), "lib.rs")]
    for name in sorted(os.listdir(os.path.join(ROOT, "crates"))):
        src = os.path.join(ROOT, "crates", name, "src")
        if os.path.isdir(src):
            lib = "lib.rs" if os.path.exists(os.path.join(src, "lib.rs")) else "main.rs"
            roots.append((name.replace("-", "_"), src, lib))
    return roots


def strip(text):
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r'"(\\.|[^"\\])*"', '""', text)


def module_files(src, root_file):
    """module path (tuple) -> file, for the files of one crate."""
    files = {}
    for dirpath, _, names in os.walk(src):
        for n in names:
            if not n.endswith(".rs"):
                continue
            path = os.path.join(dirpath, n)
            rel = os.path.relpath(path, src)[:-3].split(os.sep)
            if rel == [root_file[:-3]]:
                mod = ()
            elif rel[-1] == "mod":
                mod = tuple(rel[:-1])
            elif rel[0] == "bin":
                continue
            else:
                mod = tuple(rel)
            files[mod] = path
    return files


def expand_use(body):
    """`a::{b, c::{d, e}}` -> [a::b, a::c::d, a::c::e]."""
    body = body.strip()
    m = re.search(r"\{", body)
    if not m:
        return [re.sub(r"\s+as\s+\w+$", "", body).strip()]
    prefix = body[: m.start()]
    inner = body[m.end(): body.rfind("}")]
    parts, depth, cur = [], 0, ""
    for ch in inner:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    out = []
    for p in parts:
        if p.strip():
            out += [prefix + x if x != "self" else prefix.rstrip(":") for x in expand_use(p)]
    return out


def inline_module_at(text, pos):
    """Inline module names (`mod x {`) enclosing offset `pos`."""
    stack = []
    depth = 0
    pending = None
    i = 0
    for m in re.finditer(r"\bmod\s+(\w+)\s*\{|\{|\}", text[:pos]):
        tok = m.group(0)
        if tok.startswith("mod"):
            depth += 1
            stack.append((m.group(1), depth))
        elif tok == "{":
            depth += 1
        else:
            if stack and stack[-1][1] == depth:
                stack.pop()
            depth -= 1
    return [s[0] for s in stack]


def main():
    edges = {}
    long_files = []
    crates = crate_roots()
    for crate, src, root_file in crates:
        files = module_files(src, root_file)
        for mod, path in files.items():
            raw = open(path).read()
            n = raw.count("\n")
            rel = os.path.relpath(path, ROOT)
            is_test = os.path.basename(path) == "tests.rs" or "/tests/" in rel
            if rel.startswith("src/") and not is_test and n > MAX_LINES:
                long_files.append((rel, n))
            text = strip(raw)
            paths = []
            uses = list(re.finditer(r"\b(pub(?:\([\w:]+\))?\s+)?use\s+([^;]+);", text))
            spans = [(m.start(), m.end()) for m in uses]
            for m in uses:
                if m.group(1):
                    continue  # a re-export declares the module's interface; it is not a use
                for p in expand_use(m.group(2)):
                    paths.append((p, m.start()))
            for m in re.finditer(r"(?<![\w:])((?:crate|super|self)(?:::\w+)+)", text):
                if not any(a <= m.start() < b for a, b in spans):
                    paths.append((m.group(1), m.start()))
            # paths into a child module in code (`line::plugin(app)`)
            for m in re.finditer(r"(?<![\w:])(\w+)((?:::\w+)+)", text):
                if m.group(1) in ("crate", "super", "self") or any(a <= m.start() < b for a, b in spans):
                    continue
                if tuple(list(mod) + [m.group(1)]) in files:
                    paths.append((m.group(0), m.start()))
            for p, pos in paths:
                segs = [s.strip() for s in p.split("::") if s.strip()]
                if not segs:
                    continue
                here = list(mod) + inline_module_at(text, pos)
                if segs[0] == "crate":
                    target = segs[1:]
                elif segs[0] in ("super", "self"):
                    base = list(here)
                    while segs and segs[0] in ("super", "self"):
                        if segs[0] == "super":
                            base = base[:-1]
                        segs = segs[1:]
                    target = base + segs
                elif tuple(here + segs[:1]) in files and len(segs) > 1:
                    target = here + segs  # a path into a child module
                else:
                    continue
                # the deepest module with a file that the path passes through to an item
                best = None
                for k in range(len(target), -1, -1):
                    if tuple(target[:k]) in files:
                        best = files[tuple(target[:k])]
                        break
                if best and best != path:
                    edges.setdefault(path, set()).add(best)
    # cycles: Tarjan's strongly connected components
    index, low, on, stack, sccs, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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
            if len(comp) > 1:
                sccs.append(comp)

    sys.setrecursionlimit(10000)
    for v in list(edges):
        if v not in index:
            visit(v)
    bad = False
    for comp in sccs:
        bad = True
        names = sorted(os.path.relpath(c, ROOT) for c in comp)
        print("import cycle: " + " <-> ".join(names))
    for rel, n in long_files:
        bad = True
        print(f"too long: {rel} has {n} lines (at most {MAX_LINES})")
    nfiles = sum(len(module_files(s, r)) for _, s, r in crates)
    print(f"check_modules: {nfiles} files, {sum(len(e) for e in edges.values())} import edges, "
          f"{len(sccs)} cycles, {len(long_files)} files over {MAX_LINES} lines")
    if "-v" in sys.argv:
        for a in sorted(edges):
            print(os.path.relpath(a, ROOT), "->", ", ".join(sorted(os.path.relpath(b, ROOT) for b in edges[a])))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
