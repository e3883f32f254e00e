#!/usr/bin/env python3
"""Strip outputs and execution counts from Jupyter notebooks, in place.

Usage: python tools/strip_notebooks.py [--check] NOTEBOOK.ipynb...

Only the standard library (json) is used, so it runs without the project venv.
A notebook is rewritten only if something changed, in Jupyter's own layout
(indent=1, sorted keys, trailing newline). With --check nothing is written and
the exit status is 1 if any notebook would change.
"""

import json
import sys


def strip(nb: dict) -> bool:
    """Clear outputs/execution counts of every code cell; return True if nb changed."""
    changed = False
    for cell in nb.get("cells", []):
        if cell.get("cell_type") != "code":
            continue
        if cell.get("outputs") != []:
            cell["outputs"] = []
            changed = True
        if cell.get("execution_count") is not None:
            cell["execution_count"] = None
            changed = True
    return changed


def main(argv: list[str]) -> int:
    check = "--check" in argv
    paths = [a for a in argv if a != "--check"]
    if not paths:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    dirty = []
    for path in paths:
        with open(path, encoding="utf-8") as f:
            nb = json.load(f)
        if not strip(nb):
            continue
        dirty.append(path)
        if not check:
            with open(path, "w", encoding="utf-8") as f:
                json.dump(nb, f, indent=1, sort_keys=True, ensure_ascii=False)
                f.write("\n")
    verb = "would strip" if check else "stripped"
    for path in dirty:
        print(f"{verb} {path}")
    return 1 if (check and dirty) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
