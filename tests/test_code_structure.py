"""The code's shape, enforced: small modules, short functions, and no module reaching into another's
private names (give the lower layer a public method instead). Layers import only downward."""

import ast
from pathlib import Path

import pytest
from conftest import ROOT

PACKAGE = ROOT / "tai_drake"
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
# poses -> world -> demos -> learning -> planning -> execution -> visualisation -> the front ends
LAYERS = ["poses", "state", "world", "demos", "learning", "planning", "execution", "visualization"]


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _names_defined(tree: ast.Module) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.arg):
            out.add(node.arg)
    return out


def private_reach_ins(source: str, name: str) -> list[str]:
    """``obj._x`` where ``_x`` is not defined in this module (obj not self/cls), and imports of ``_x``."""
    tree, found = ast.parse(source), []
    own = _names_defined(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")) and node.attr not in own:
                found.append(f"{name}:{node.lineno}: {ast.unparse(node.value)}.{node.attr}")
        if isinstance(node, ast.ImportFrom):
            found += [f"{name}:{node.lineno}: imports {a.name} from {node.module}"
                      for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else None


def upward_imports(path: Path) -> list[str]:
    module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    mine = _layer(module)
    if mine is None:
        return []
    found = []
    for node in ast.walk(_tree(path)):
        targets = [node.module] if isinstance(node, ast.ImportFrom) and node.module else \
            [a.name for a in node.names] if isinstance(node, ast.Import) else []
        for target in targets:
            theirs = _layer(target) if target.startswith("tai_drake.") else None
            if theirs is not None and theirs > mine:
                found.append(f"{module}:{node.lineno} imports {target}")
    return found


def test_every_module_is_under_500_lines():
    long = {str(p.relative_to(ROOT)): n for p in _modules() if (n := p.read_text().count("\n")) >= MAX_MODULE_LINES}
    assert long == {}


def test_every_function_is_under_80_lines():
    long = [f"{p.relative_to(ROOT)}:{n.lineno} {n.name} ({n.end_lineno - n.lineno + 1} lines)"
            for p in _modules() for n in ast.walk(_tree(p))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert long == []


def test_no_module_reaches_into_another_modules_private_names():
    assert [r for p in _modules() for r in private_reach_ins(p.read_text(), str(p.relative_to(ROOT)))] == []


def test_tests_benchmarks_and_tutorials_use_public_names_only():
    """What a test needs of a module is part of its public surface: name it so."""
    files = sorted(p for d in ("tests", "benchmarks", "tutorials") for p in (ROOT / d).rglob("*.py")
                   if p.name != "test_code_structure.py")  # its own probes plant reach-ins on purpose
    assert [r for p in files for r in private_reach_ins(p.read_text(), str(p.relative_to(ROOT)))] == []


def test_no_layer_imports_a_higher_one():
    assert [r for p in _modules() for r in upward_imports(p)] == []


@pytest.mark.parametrize("source, expected", [
    ("import m\nm._hidden()\n", 1),            # another module's private function
    ("from m import _hidden\n", 1),            # imported by name
    ("class A:\n    def f(self, o):\n        return o._x\n    def g(self):\n        self._x = 1\n", 0),  # own class
])
def test_the_scan_finds_reach_ins(source, expected):
    """The rule can fail: a planted reach-in is found, a module's own private attribute is not."""
    assert len(private_reach_ins(source, "probe.py")) == expected
