"""The packages depend one way: teleop -> controller -> tasks, every import at module level."""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYERS = {"tasks": 0, "controller": 1, "teleop": 2}


def _imports(path: pathlib.Path) -> list[tuple[str, bool]]:
    """(imported top-level package, at module level?) for every import in a file."""
    tree = ast.parse(path.read_text())
    top_level = {id(node) for node in tree.body}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [(n.split(".")[0], id(node) in top_level) for n in names]
    return found


def test_dependencies_point_down_only():
    upward = []
    for package, level in LAYERS.items():
        for path in sorted((ROOT / package).rglob("*.py")):
            for name, _ in _imports(path):
                if name in LAYERS and LAYERS[name] > level:
                    upward.append(f"{path.relative_to(ROOT)} imports {name}")
    assert upward == []


def test_controller_and_tasks_import_nothing_inside_functions():
    late = []
    for package in ("controller", "tasks"):
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            module_level = set()
            for node in tree.body:
                module_level.add(id(node))
                if isinstance(node, ast.If):  # `if TYPE_CHECKING:` blocks count as module level
                    module_level.update(id(n) for n in node.body)
            for node in ast.walk(tree):
                if isinstance(node, ast.Import | ast.ImportFrom) and id(node) not in module_level:
                    late.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert late == []


def test_the_checker_sees_an_upward_import(tmp_path):
    bad = tmp_path / "mod.py"
    bad.write_text("import os\n\ndef f():\n    from controller import robot\n")
    assert ("controller", False) in _imports(bad)
    assert ("os", True) in _imports(bad)


def test_no_package_imports_our_own_packages_inside_functions():
    late = []
    for package in LAYERS:
        for path in sorted((ROOT / package).rglob("*.py")):
            for name, at_top in _imports(path):
                if name in LAYERS and not at_top:
                    late.append(f"{path.relative_to(ROOT)} imports {name} late")
    assert late == []
