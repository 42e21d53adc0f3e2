#!/usr/bin/env python3
"""Blocks of N or more lines (default 6) that occur more than once in the C++
sources, for finding copies to merge.

    scripts/find_copies.py [--lines N] [DIR ...]     (default: src include)

Lines are compared with their indentation and trailing spaces removed; blank
lines, comment-only lines, lines of only braces, `} else {`, access
specifiers and `#include`s are left out (they neither count towards N nor
break a block). Overlapping windows of the same
copy are merged: each copy is printed once, with every place it occurs
(file:first-last line) and its first lines.
"""

import argparse
import os
import re
import sys
from collections import defaultdict

TRIVIAL = re.compile(r"^([{}();,]*|\} else \{|public:|private:|protected:|#include .*|"
                     r"#pragma once|namespace \w+ \{|\}  // namespace.*|//.*|/\*.*|\*.*|///.*)$")


def lines_of(path):
    out = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for n, raw in enumerate(f, 1):
            s = raw.strip()
            if s and not TRIVIAL.match(s):
                out.append((n, s))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lines", type=int, default=6)
    ap.add_argument("dirs", nargs="*", default=["src", "include"])
    a = ap.parse_args()
    n = a.lines
    files = {}
    for d in a.dirs:
        for root, _, names in os.walk(d):
            for name in sorted(names):
                if name.endswith((".cpp", ".h", ".hpp", ".cc")):
                    p = os.path.join(root, name)
                    files[p] = lines_of(p)
    where = defaultdict(list)  # window text -> [(file, index)]
    for p, ls in files.items():
        for i in range(len(ls) - n + 1):
            where["\n".join(s for _, s in ls[i:i + n])].append((p, i))
    # windows that repeat, grouped into maximal runs per pair of places
    seen = set()
    copies = []
    for text, places in where.items():
        if len(places) < 2:
            continue
        key = tuple(places)
        if key in seen:
            continue
        # extend each run: the same places shifted by k while the windows still match
        first = places
        k = 0
        while True:
            nxt = [(p, i + k + 1) for p, i in first]
            if all(i + n <= len(files[p]) for p, i in nxt):
                t = {"\n".join(s for _, s in files[p][i:i + n]) for p, i in nxt}
                if len(t) == 1 and len(where[t.pop()]) == len(first):
                    k += 1
                    seen.add(tuple(nxt))
                    continue
            break
        # skip a run that is the tail of an earlier one
        prev = tuple((p, i - 1) for p, i in first)
        if prev in seen or (all(i > 0 for _, i in first) and len(where.get(
                "\n".join(s for _, s in files[first[0][0]][first[0][1] - 1:first[0][1] - 1 + n]), [])) == len(first)
                and all("\n".join(s for _, s in files[p][i - 1:i - 1 + n]) ==
                        "\n".join(s for _, s in files[first[0][0]][first[0][1] - 1:first[0][1] - 1 + n])
                        for p, i in first)):
            seen.add(key)
            continue
        seen.add(key)
        copies.append((first, n + k))
    for places, length in sorted(copies, key=lambda c: -c[1]):
        spans = []
        for p, i in places:
            ls = files[p]
            spans.append("%s:%d-%d" % (p, ls[i][0], ls[i + length - 1][0]))
        p0, i0 = places[0]
        print("%d lines, %d places: %s" % (length, len(places), "  ".join(spans)))
        for _, s in files[p0][i0:i0 + min(length, 3)]:
            print("    " + s)
    print("%d repeated blocks of >= %d lines" % (len(copies), n), file=sys.stderr)


if __name__ == "__main__":
    main()
