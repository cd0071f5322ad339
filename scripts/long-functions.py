#!/usr/bin/env python3
"""Lists the functions of the non-test Rust code longer than a limit (80
lines by default), longest first: `scripts/long-functions.py [LIMIT]`.
Test code is left out: `tests/` and `benches/` folders and `#[cfg(test)]`
modules. Exits 1 when it lists any."""

import pathlib
import re
import sys

LIMIT = int(sys.argv[1]) if len(sys.argv) > 1 else 80
ROOT = pathlib.Path(__file__).resolve().parent.parent
FN = re.compile(r"^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)")


def code(line):
    """The line without its string literals and // comment, for counting braces."""
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "''", line)
    return line.split("//", 1)[0]


def long_functions(path):
    lines = path.read_text().splitlines()
    found, i, skip_depth, depth = [], 0, None, 0
    while i < len(lines):
        line = lines[i]
        if skip_depth is None and line.strip() == "#[cfg(test)]":
            skip_depth = depth
        match = FN.match(line)
        if match and skip_depth is None and not line.rstrip().endswith(";"):
            start, body_depth, opened = i, depth, False
            while i < len(lines):
                text = code(lines[i])
                depth += text.count("{") - text.count("}")
                opened = opened or "{" in text
                if opened and depth == body_depth:
                    break
                if not opened and text.rstrip().endswith(";"):
                    break
                i += 1
            if i - start + 1 > LIMIT:
                found.append((i - start + 1, f"{path.relative_to(ROOT)}:{start + 1}", match.group(6)))
            i += 1
            continue
        text = code(line)
        depth += text.count("{") - text.count("}")
        if skip_depth is not None and depth <= skip_depth and "}" in text:
            skip_depth = None
        i += 1
    return found


def main():
    found = []
    for path in sorted(ROOT.rglob("*.rs")):
        parts = path.relative_to(ROOT).parts
        if parts[0] in ("target", "tests", "benches") or "tests" in parts or "node_modules" in parts:
            continue
        found += long_functions(path)
    for length, place, name in sorted(found, reverse=True):
        print(f"{length:4} lines  {name}  {place}")
    print(f"{len(found)} functions over {LIMIT} lines")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
