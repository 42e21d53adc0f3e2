#!/usr/bin/env python3
"""Checks that the files of a unity-built target (src/ros/, test/ros/unit/:
CMake's UNITY_BUILD, PROPEML_UNITY_BUILD) can share one translation unit in
any batching: no name is defined at namespace scope (a file-scope constant,
type, alias or function, in an unnamed namespace or not) by more than one
file of the same folder. Two such files compile apart and fail together, so a
collision shows only when CMake happens to batch them together. Exits 1
naming each name and its files.

A heuristic, not a C++ parser: it reads the lines at namespace scope (brace
depth counted outside comments and literals, namespace braces not counted)
that start a declaration. Not counted: using-declarations (`using a::b;`,
which may repeat), qualified names (member definitions), template
specialisations (`template <>`), TEST bodies and macros.

Usage: scripts/check_unity_names.py [REPO_ROOT]
"""
import collections
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from long_functions import blank  # comments, literals and preprocessor lines blanked, lines kept  # noqa: E402

FOLDERS = ["src/ros", "test/ros/unit"]

DECL = [
    re.compile(r"(?:struct|class|union|enum(?:\s+class)?)\s+([A-Za-z_]\w*)\s*(?:final\s*)?[:{;]"),
    re.compile(r"using\s+([A-Za-z_]\w*)\s*="),
    # a function or a variable: type words, then the name, then ( = { [ ;
    re.compile(r"(?:template\s*<[^>]+>\s*)?(?:(?:static|inline|constexpr|const|extern|\[\[\w+\]\])\s+)*"
               r"[A-Za-z_][\w:<>,]*(?:\s*[*&]+\s*|\s+)(?:[A-Za-z_][\w:<>,]*(?:\s*[*&]+\s*|\s+))*"
               r"([A-Za-z_]\w*)\s*(?:\(|=|\{|\[|;)"),
]
SKIP = re.compile(r"(?:namespace\b|using\s+namespace\b|using\s+[\w:]+::\w+\s*;|return\b|TEST|TYPED_TEST|"
                  r"INSTANTIATE_|#|template\s*<\s*>|extern\s+\"C\")")


def names_at_namespace_scope(path):
    """The names a file declares at namespace scope, with their line numbers."""
    with open(path, encoding="utf-8", errors="replace") as f:
        lines = blank(f.read()).split("\n")
    found, stack, pending_namespace, after_template_spec = [], [], False, False
    for number, line in enumerate(lines, 1):
        s = line.strip()
        at_namespace_scope = all(kind == "namespace" for kind in stack)
        if at_namespace_scope and s and not s.startswith(("}", "{", ")", ",")) and not after_template_spec:
            if not SKIP.match(s):
                for d in DECL:
                    m = d.match(s)
                    if m:
                        found.append((m.group(1), number))
                        break
        after_template_spec = at_namespace_scope and bool(re.match(r"template\s*<\s*>\s*$", s))
        for m in re.finditer(r"\bnamespace\b[\w\s:]*(?=\{)|[{}]", line):
            tok = m.group(0)
            if tok.startswith("namespace"):
                pending_namespace = True
            elif tok == "{":
                stack.append("namespace" if pending_namespace else "block")
                pending_namespace = False
            elif stack:
                stack.pop()
    return found


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    errors, files = [], 0
    for folder in FOLDERS:
        where = collections.defaultdict(list)
        top = os.path.join(root, folder)
        for entry in sorted(os.listdir(top)):
            if not entry.endswith(".cpp"):
                continue
            files += 1
            for name, number in names_at_namespace_scope(os.path.join(top, entry)):
                where[name].append(f"{folder}/{entry}:{number}")
        for name, places in sorted(where.items()):
            if len({p.rsplit(":", 1)[0] for p in places}) > 1:
                errors.append(f"{name}: defined at namespace scope in {', '.join(places)}")
    for e in errors:
        print("check_unity_names: " + e, file=sys.stderr)
    print(f"check_unity_names: {files} files of {len(FOLDERS)} unity-built folders, {len(errors)} names in more than one")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
