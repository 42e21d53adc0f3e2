#!/usr/bin/env python3
"""Lists the C++ functions longer than N lines (default 100), longest first.

    scripts/long_functions.py [--lines N] [--fail-over M] [--root DIR] [DIR ...]
                                                     (default DIRs: src include)

A function's length runs from the first line of its signature (its template
line too) to its closing brace, the braces matched with comments, string and
character literals (raw strings too) and preprocessor lines blanked out. A
function is a `{` block at namespace level or directly in a class body whose
header ends in `)` and optional qualifiers (const, noexcept, override, a
trailing return type) or in a constructor's initialiser list; the lambdas and
blocks inside a function count towards it. Namespace, class, enum and
initialiser blocks are not functions (the member functions in a class are).

--fail-over M: also exit 1 if a function is over M lines (the ctest
core.function_length runs it with M = 120 on src and include).
"""

import argparse
import os
import re
import sys

EXTENSIONS = (".cpp", ".cc", ".h", ".hpp")
SCOPE = re.compile(r"\b(namespace|class|struct|union|enum|extern)\b")
CONTROL = re.compile(r"^(if|for|while|switch|catch|do|else|try)\b")
# one qualifier at the end of a function's header (stripped one after the other)
QUALIFIER = re.compile(r"\s*(\bconst|\bnoexcept|\boverride|\bfinal|\bvolatile|&&|&|->\s*[\w:<>,*& ]+)$")
ACCESS = re.compile(r"^\s*(public|private|protected)\s*:(?!:)")
# `) [qualifiers] : member(...)` -- a constructor with an initialiser list
CTOR_INIT = re.compile(r"\)[\w\s]*:(?!:)")
RAW_STRING = re.compile(r'(?:u8|u|U|L)?R"([^ ()\\\t\n]{0,16})\(')


def blank(text):
    """The text with comments, literals and preprocessor lines replaced by
    spaces (newlines kept, so the line numbers stay)."""
    out = []
    i, n = 0, len(text)
    at_line_start = True  # only blanks since the last newline
    while i < n:
        c = text[i]
        if at_line_start and c == "#":  # a preprocessor line, with its continuations
            k = i
            while True:
                k = text.find("\n", k)
                if k < 0:
                    k = n
                    break
                if text[k - 1] != "\\":
                    break
                k += 1
        elif text.startswith("//", i):
            k = text.find("\n", i)
            k = n if k < 0 else k
        elif text.startswith("/*", i):
            k = text.find("*/", i + 2)
            k = n if k < 0 else k + 2
        elif c in "uULR" and (m := RAW_STRING.match(text, i)) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            end = text.find(")" + m.group(1) + '"', m.end())
            k = n if end < 0 else end + len(m.group(1)) + 2
        elif c == '"' or (c == "'" and not (i > 0 and text[i - 1].isalnum() and text[i + 1:i + 2].isalnum())):
            # a literal to its closing quote (a ' between digits is a digit separator)
            k = i + 1
            while k < n and text[k] != c and text[k] != "\n":
                k += 2 if text[k] == "\\" else 1
            k = min(k + 1, n)
        else:
            out.append(c)
            at_line_start = c == "\n" or (at_line_start and c in " \t")
            i += 1
            continue
        out.append(re.sub(r"[^\n]", " ", text[i:k]))
        at_line_start = False
        i = k
    return "".join(out)


def matching(code, i):
    """The index of the bracket closing the one at i."""
    pairs = {"{": "}", "(": ")", "[": "]"}
    depth = 0
    opening, closing = code[i], pairs[code[i]]
    for j in range(i, len(code)):
        if code[j] == opening:
            depth += 1
        elif code[j] == closing:
            depth -= 1
            if depth == 0:
                return j
    return len(code) - 1


def kind_of(header):
    """'function', 'scope' (its blocks may hold functions) or 'other'."""
    h = " ".join(header.split())
    if not h:
        return "other"
    if CONTROL.match(h) or h.endswith("=") or h.endswith("]"):
        return "other"
    if CTOR_INIT.search(h):
        return "function"
    bare = h
    while (m := QUALIFIER.search(bare)) and m.start() > 0:
        bare = bare[:m.start()]
    if bare.endswith(")"):
        return "function" if "(" in bare else "other"
    if SCOPE.search(h):
        return "scope"
    return "other"


def functions(path):
    """(first line, last line, name) of each function in a file."""
    with open(path, encoding="utf-8", errors="replace") as f:
        code = blank(f.read())
    line_starts = [0] + [m.end() for m in re.finditer("\n", code)]

    def line_of(pos):
        lo, hi = 0, len(line_starts) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if line_starts[mid] <= pos:
                lo = mid
            else:
                hi = mid - 1
        return lo + 1

    found = []

    def scan(begin, end):
        """Scans a namespace-level or class-level stretch of code."""
        header_start = begin
        i = begin
        while i < end:
            c = code[i]
            if c in ";}":
                header_start = i + 1
            elif c in "([":  # braces in parentheses (default arguments) are no blocks
                i = matching(code, i)
            elif c == "{":
                close = matching(code, i)
                header = code[header_start:i]
                if m := ACCESS.match(header):
                    header_start += m.end()
                    header = code[header_start:i]
                h = " ".join(header.split())
                if CTOR_INIT.search(h) and re.search(r"[\w>]$", h):
                    i = close + 1  # a member's brace initialiser: the header goes on
                    continue
                kind = kind_of(header)
                if kind == "function":
                    first = header_start + len(header) - len(header.lstrip())
                    name = re.split(r"[\s*&]", h.split("(")[0].strip())[-1]
                    found.append((line_of(first), line_of(close), name))
                elif kind == "scope":
                    scan(i + 1, close)
                i = close
                header_start = close + 1
            i += 1

    scan(0, len(code))
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lines", type=int, default=100, help="list the functions over this many lines")
    ap.add_argument("--fail-over", type=int, default=None, help="exit 1 if a function is over this many lines")
    ap.add_argument("--root", default=".", help="DIRs are relative to this folder")
    ap.add_argument("dirs", nargs="*", default=["src", "include"])
    a = ap.parse_args()
    rows = []
    for d in a.dirs:
        top = os.path.join(a.root, d)
        if not os.path.isdir(top):
            print(f"long_functions.py: no folder {top}", file=sys.stderr)
            return 2
        for base, subdirs, names in os.walk(top):
            subdirs.sort()
            for name in sorted(names):
                if name.endswith(EXTENSIONS):
                    path = os.path.join(base, name)
                    for first, last, fname in functions(path):
                        rows.append((last - first + 1, os.path.relpath(path, a.root), first, last, fname))
    shown = a.lines if a.fail_over is None else min(a.lines, a.fail_over)
    for length, rel, first, last, fname in sorted((r for r in rows if r[0] > shown), key=lambda r: (-r[0], r[1], r[2])):
        print(f"{length:5d}  {rel}:{first}-{last}  {fname}")
    print(f"long_functions.py: {len(rows)} functions, {sum(r[0] > shown for r in rows)} over {shown} lines")
    if a.fail_over is not None:
        over = sum(r[0] > a.fail_over for r in rows)
        if over:
            print(f"long_functions.py: FAILED: {over} over the limit of {a.fail_over} lines")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
