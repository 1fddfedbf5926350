"""A plain install (no extras) has everything the defaults import.

Every third-party module that ``ogmp`` imports anywhere (late imports inside functions included) must
come from a distribution named in the package's base requirements, unless it is one of the optional
integrations below, each of which is declared in an extra. Read from the installed package's metadata,
so the check sees what ``pip install ogmp`` would install.
"""

from __future__ import annotations

import ast
import importlib.metadata
import pathlib
import re
import sys

import ogmp

PACKAGE = pathlib.Path(ogmp.__file__).parent
#: optional integrations: import name → (the extra that declares it, its distribution)
OPTIONAL = {"ray": ("ray", "ray")}
#: import names whose distribution metadata does not list them (cmeel-packaged wheels)
DISTRIBUTION_OF = {"pinocchio": "pin"}


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _imports() -> dict[str, list[str]]:
    """Top-level module → the files of ``ogmp`` that import it (every ``import`` statement in the tree)."""
    found: dict[str, list[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], []).append(str(path.relative_to(PACKAGE.parent)))
    return found


def _requirements() -> tuple[set[str], dict[str, set[str]]]:
    """Base requirement names, and each extra's, from the installed metadata."""
    base: set[str] = set()
    extras: dict[str, set[str]] = {}
    for line in importlib.metadata.requires("ogmp") or []:
        name = _canonical(re.split(r"[\s<>=!~;\[]", line, maxsplit=1)[0])
        marker = re.search(r"extra\s*==\s*['\"]([^'\"]+)['\"]", line)
        if marker:
            extras.setdefault(marker.group(1), set()).add(name)
        else:
            base.add(name)
    return base, extras


def test_every_import_of_the_package_is_a_base_requirement():
    base, extras = _requirements()
    distributions = importlib.metadata.packages_distributions()
    missing = {}
    for module, files in sorted(_imports().items()):
        if module == "ogmp" or module in sys.stdlib_module_names or module == "__future__":
            continue
        if module in OPTIONAL:  # need not be installed: its extra must name it
            extra, distribution = OPTIONAL[module]
            assert distribution in extras.get(extra, set()), f"{module!r} is not in the {extra!r} extra"
            continue
        names = {_canonical(d) for d in distributions.get(module, [])} | (
            {DISTRIBUTION_OF[module]} if module in DISTRIBUTION_OF else set()
        )
        assert names, f"{module!r} (imported by {files[0]}) is not installed, or its distribution is unknown"
        if not names & base:
            missing[module] = (sorted(names), files[0])
    assert not missing, f"imported but not base requirements: {missing}"


def test_the_default_qp_solver_is_a_base_requirement():
    """``MPCOracle()`` solves with DAQP by default: a plain install must bring it."""
    import inspect

    from ogmp.oracles import MPCOracle

    default = inspect.signature(MPCOracle.__init__).parameters["solver"].default
    base, _ = _requirements()
    assert default == "daqp" and "daqp" in base
