#!/usr/bin/env python3
"""Checks the core's layout: every header and source of the ROS-free core
(include/propeml/<stage>/, src/core/<stage>/) includes only its own stage and
the stages before it, and nothing of ROS; and that the list of parameter
tables in include/propeml/common/param_table.h names every paramTable<P>()
specialisation of src/ (and, after it, its file). Exits 1 naming each wrong
include and each table the list misses.

Usage: scripts/check_layout.py [REPO_ROOT]
"""
import os
import re
import sys

# The stages in the order data flows through them; a stage may include
# itself and those before it.
STAGES = ["common", "io", "map", "features", "models", "learning", "decisions", "draw"]
ROOTS = ["include/propeml", "src/core"]
PROPEML_INCLUDE = re.compile(r'^\s*#\s*include\s+"propeml/([^"]+)"', re.M)
ROS_INCLUDE = re.compile(r'^\s*#\s*include\s+[<"](ros|tf2\w*|sensor_msgs|geometry_msgs|std_msgs|nav_msgs|visualization_msgs)/', re.M)


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    errors, files = [], 0
    for base in ROOTS:
        top = os.path.join(root, base)
        for entry in sorted(os.listdir(top)):
            path = os.path.join(top, entry)
            if entry == "ros" and base == "include/propeml":
                continue  # the ROS wrapper's headers
            if not os.path.isdir(path):
                errors.append(f"{base}/{entry}: a core file outside the stage folders {STAGES}")
                continue
            if entry not in STAGES:
                errors.append(f"{base}/{entry}/: not a stage (stages: {STAGES})")
                continue
            rank = STAGES.index(entry)
            for name in sorted(os.listdir(path)):
                if not name.endswith((".h", ".cpp")):
                    continue
                files += 1
                rel = f"{base}/{entry}/{name}"
                text = open(os.path.join(path, name), encoding="utf-8").read()
                for m in PROPEML_INCLUDE.finditer(text):
                    target = m.group(1).split("/")[0]
                    if target not in STAGES:
                        errors.append(f"{rel}: includes propeml/{m.group(1)} (not a core stage)")
                    elif STAGES.index(target) > rank:
                        errors.append(f"{rel}: includes propeml/{m.group(1)}, a later stage than {entry}/")
                for m in ROS_INCLUDE.finditer(text):
                    errors.append(f"{rel}: includes {m.group(1)}/...: the core is ROS-free")
    tables = check_table_list(root, errors)
    for e in errors:
        print(e)
    print(f"check_layout: {files} files of the core, {tables} parameter tables, {len(errors)} wrong")
    return 1 if errors or files == 0 else 0


TABLE = re.compile(r"^const ParamTable<(\w+)>& paramTable<\1>\(\)", re.M)


def check_table_list(root, errors):
    """Every paramTable<P>() specialisation of src/ is in param_table.h's list, with its file."""
    header = open(os.path.join(root, "include/propeml/common/param_table.h"), encoding="utf-8").read()
    listed = " ".join(line.strip().lstrip("/") for line in header.splitlines() if line.strip().startswith("///"))
    tables = 0
    for folder, _, names in sorted(os.walk(os.path.join(root, "src"))):
        for name in sorted(names):
            if not name.endswith(".cpp"):
                continue
            path = os.path.join(folder, name)
            rel = os.path.relpath(path, os.path.join(root, "src"))
            rel = rel[len("core/"):] if rel.startswith("core/") else rel
            for m in TABLE.finditer(open(path, encoding="utf-8").read()):
                tables += 1
                struct = m.group(1)
                at = listed.find(struct)
                if at < 0 or rel not in listed[at:]:
                    errors.append(f"{rel}: paramTable<{struct}>() is not in param_table.h's list of tables "
                                  f"(with its file {rel})")
    return tables


if __name__ == "__main__":
    sys.exit(main())
