#!/usr/bin/env python3
"""Checks the core's layout: every header and source of the ROS-free core
(include/propeml/<stage>/, src/core/<stage>/) includes only its own stage and
the stages before it, and nothing of ROS. Exits 1 naming each wrong include.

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
    for e in errors:
        print(e)
    print(f"check_layout: {files} files of the core, {len(errors)} wrong includes")
    return 1 if errors or files == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
