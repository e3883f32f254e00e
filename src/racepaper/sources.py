"""Which of the package's source files decide a result: the racing code, found by its imports.

A cached campaign case, or a track's LMPC data, must be recomputed when the code that made it
changes, and only then: editing a figure, a table writer, the benchmark or a notebook changes
no race.  :func:`closure` follows the package-relative imports (``from .x import``, ``from ..x
import``, ``from . import x``, ``import racepaper.x``; at module level or inside functions) from
a set of entry modules and returns every package file they reach, each package's
``__init__.py`` included (it runs on import).  :data:`RACING` is the entry of a campaign
case (:func:`racepaper.campaign.run_case` and the case generation), :data:`DATA` the entry of
``make data`` (:mod:`racepaper.offline`).

Only the standard library is used, so the ``Makefile`` can ask before the project's ``.venv``
exists::

    python3 src/racepaper/sources.py racing      # one path per line, relative to the cwd
    python3 src/racepaper/sources.py data
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

__all__ = ["PACKAGE_DIR", "RACING", "DATA", "NOT_RACING", "closure", "module_file"]

#: The package's folder (``src/racepaper``).
PACKAGE_DIR = Path(__file__).resolve().parent
#: Entry modules of a campaign case (dotted names inside the package).
RACING: tuple[str, ...] = ("campaign",)
#: Entry modules of ``make data`` (the offline LMPC laps and the minimum-lap-time limit).
DATA: tuple[str, ...] = ("offline", "ocp")
#: Modules a case's code imports that decide no result: the registry only says which cases
#: exist, and every case carries its own seed, index, variant and track into its cache key.
NOT_RACING: tuple[str, ...] = ("registry",)


def module_file(name: str, package_dir: Path = PACKAGE_DIR) -> Path | None:
    """The file of package module ``name`` (dotted, relative to the package; ``""`` is the
    package itself), or None if there is none."""
    base = package_dir.joinpath(*name.split(".")) if name else package_dir
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _imports(path: Path, name: str, package_dir: Path, top: str) -> set[str]:
    """Dotted package-relative names of the modules ``path`` (module ``name``) imports."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if name else []
    pkg = here if is_pkg else here[:-1]            # the package a relative import starts in
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level - 1 > len(pkg):
                    raise ImportError(f"{path}: relative import beyond the package")
                parts = pkg[:len(pkg) - (node.level - 1)]
            elif node.module and (node.module == top or node.module.startswith(top + ".")):
                parts = []
            else:
                continue
            mod = node.module or ""
            if not node.level:
                mod = mod[len(top):].lstrip(".")
            base = ".".join(p for p in [*parts, *([mod] if mod else [])] if p)
            out.add(base)
            for alias in node.names:            # `from . import params`: a submodule
                sub = f"{base}.{alias.name}" if base else alias.name
                if module_file(sub, package_dir) is not None:
                    out.add(sub)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == top or alias.name.startswith(top + "."):
                    out.add(alias.name[len(top):].lstrip("."))
    return out


def closure(entries, package_dir: Path | str = PACKAGE_DIR, exclude=()) -> list[Path]:
    """Every package file that the modules ``entries`` (dotted, package-relative) import,
    directly or not, themselves and the ``__init__.py`` of every package on the way included;
    sorted.  Modules in ``exclude`` are neither listed nor followed.  An entry that does not
    exist is a ``ValueError``."""
    package_dir = Path(package_dir).resolve()
    top = package_dir.name
    todo = list(entries)
    for e in todo:
        if module_file(e, package_dir) is None:
            raise ValueError(f"no module {top}.{e} in {package_dir}")
    seen: set[str] = set(exclude)
    files: set[Path] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parts = name.split(".") if name else []
        for i in range(len(parts)):                 # parent packages run first
            parent = ".".join(parts[:i])
            if parent not in seen:
                todo.append(parent)
        f = module_file(name, package_dir)
        if f is None:
            continue                                # `from .x import y` with y a name, not a module
        files.add(f)
        todo.extend(_imports(f, name, package_dir, top) - seen)
    return sorted(files)


def main(argv: list[str]) -> int:
    sets = {"racing": (RACING, NOT_RACING), "data": (DATA, NOT_RACING)}
    if len(argv) != 1 or argv[0] not in sets:
        print(f"usage: python3 {Path(__file__).name} {{{'|'.join(sets)}}}", file=sys.stderr)
        return 2
    cwd = Path.cwd().resolve()
    entries, exclude = sets[argv[0]]
    for f in closure(entries, exclude=exclude):
        try:
            print(f.relative_to(cwd))
        except ValueError:
            print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
