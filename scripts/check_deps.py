#!/usr/bin/env python3
"""The part dependency graph of nscd, from the #include lines (docs/architecture.md).

A part is a folder: src/<part>/ with its headers in include/nscd/<part>/; apps/ and tests/
sit above every part. A file of part A that includes "nscd/B/..." makes A depend on B.
The graph must be acyclic and every header must live in a part folder. Prints the parts in
dependency order (lowest first) with what each uses; exits 1 on a cycle or a stray header.

    scripts/check_deps.py [ROOT] [--dot]
"""
import os
import re
import sys

INC = re.compile(r'^\s*#\s*include\s+"nscd/([^"]+)"', re.M)


def part_of(root, path):
    rel = os.path.relpath(path, root).split(os.sep)
    if rel[0] == "src" and len(rel) >= 3:
        return rel[1]
    if rel[:2] == ["include", "nscd"] and len(rel) >= 4:
        return rel[2]
    return None


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    root = args[0] if args else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    deps, stray, uses = {}, [], {}
    for top in ("src", os.path.join("include", "nscd")):
        for d, _, files in os.walk(os.path.join(root, top)):
            for f in files:
                if not f.endswith((".cpp", ".hpp", ".h")):
                    continue
                path = os.path.join(d, f)
                part = part_of(root, path)
                if part is None:
                    stray.append(os.path.relpath(path, root))
                    continue
                deps.setdefault(part, set())
                for inc in INC.findall(open(path, encoding="utf-8").read()):
                    target = inc.split("/")[0] if "/" in inc else None
                    if target is None:
                        stray.append(f"{os.path.relpath(path, root)}: #include \"nscd/{inc}\" (not in a part folder)")
                        continue
                    if target != part:
                        deps[part].add(target)
                        uses.setdefault((part, target), set()).add(os.path.relpath(path, root))
    for part in list(deps):
        for t in deps[part]:
            deps.setdefault(t, set())
    # Topological order (Kahn), lowest parts first; what remains lies on a cycle.
    order, left = [], {p: set(ds) for p, ds in deps.items()}
    while True:
        ready = sorted(p for p, ds in left.items() if not ds)
        if not ready:
            break
        for p in ready:
            order.append(p)
            del left[p]
        for ds in left.values():
            ds.difference_update(ready)
    ok = True
    if "--dot" in sys.argv:
        print("digraph parts {")
        for p in sorted(deps):
            for t in sorted(deps[p]):
                print(f"  {p} -> {t};")
        print("}")
        return 0
    for p in order:
        print(f"{p:10s} uses {', '.join(sorted(deps[p])) or '-'}")
    if left:
        ok = False
        print("CYCLE among parts:", ", ".join(sorted(left)))
        for p in sorted(left):
            for t in sorted(left[p]):
                print(f"  {p} -> {t}: {', '.join(sorted(uses.get((p, t), [])))}")
    if stray:
        ok = False
        print("files outside the part folders:")
        for s in stray:
            print("  " + s)
    print("part graph acyclic" if ok else "part graph check FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
