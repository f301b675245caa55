"""Every third-party package the code imports is declared in pyproject.toml.

A package that only arrived as another one's dependency, or was installed by hand, works
on the machine it was installed on and fails on a new one (pygame and hidapi did: the
gamepad and SpaceMouse sources imported them, CI passed on a machine that had them, and
``import teleop.devices`` failed on a fresh install).
"""

import importlib.metadata
import pathlib
import re
import sys

import pytest

from .test_layering import ROOT, _imports

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

OWN = {"controller", "tasks", "teleop", "tests"}
NOT_INSTALLED_HERE = {"pydrake": "drake", "threadpoolctl": "threadpoolctl"}
"""Optional imports (guarded by ``except ImportError``) whose package CI does not
install, so the installed metadata cannot name their distribution."""


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared() -> set[str]:
    """Every distribution pyproject.toml asks for, in its dependencies or any extra."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = list(project["dependencies"])
    for extra in project.get("optional-dependencies", {}).values():
        requirements += extra
    return {_normalise(re.match(r"[A-Za-z0-9_.\-]+", r).group()) for r in requirements}


def undeclared_imports(
    files: list[pathlib.Path], declared: set[str], root: pathlib.Path = ROOT
) -> list[str]:
    """``file: module (distribution)`` for each third-party import in ``files`` that no
    distribution in ``declared`` provides (file paths relative to ``root``).
    """
    providers = importlib.metadata.packages_distributions()
    missing: list[str] = []
    for path in files:
        for module, _ in _imports(path):
            if module in OWN or module in sys.stdlib_module_names:
                continue
            dists = providers.get(module) or [NOT_INSTALLED_HERE.get(module, module)]
            if not any(_normalise(d) in declared for d in dists):
                line = f"{path.relative_to(root)}: {module} ({', '.join(dists)})"
                if line not in missing:
                    missing.append(line)
    return missing


def _project_files() -> list[pathlib.Path]:
    return sorted(p for package in OWN for p in (ROOT / package).rglob("*.py"))


def test_every_imported_package_is_declared():
    missing = undeclared_imports(_project_files(), _declared())
    assert not missing, "declare these in pyproject.toml:\n" + "\n".join(missing)


def test_the_check_sees_an_undeclared_import(tmp_path):
    source = tmp_path / "uses_pygame.py"
    source.write_text("import math\nimport numpy as np\nfrom pygame import joystick\n")
    without_pygame = _declared() - {"pygame"}
    assert undeclared_imports([source], without_pygame, tmp_path) == [
        "uses_pygame.py: pygame (pygame)"
    ]
    assert undeclared_imports([source], _declared(), tmp_path) == []
