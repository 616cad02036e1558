"""The package's layering, read from its source with :mod:`ast`: no cycles, no upward imports.

Every ``import`` and ``from ... import`` in every module counts, also those inside functions
(a lazy import is still a dependency). A module may import modules of its own layer (without a
cycle) and of any lower layer, never of a higher one. The package root (``softtwin/__init__.py``)
is the API's face: it registers the environments and loads the public names lazily, and no
module may import from it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import softtwin

PACKAGE = Path(softtwin.__file__).parent

#: Layer of each top-level module or subpackage of softtwin, lowest first.
LAYERS: list[tuple[str, ...]] = [
    ("config", "io", "checks", "presets"),
    ("model", "contact"),
    ("engine",),
    ("plotting",),
    ("sim", "grasp", "control"),
    ("envs", "agents"),
    ("policies", "sysid", "sweep", "reproduce"),
    ("cli", "__main__"),
]
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, root: Path, modules: set[str]) -> set[str]:
    """The package's modules that the file at ``path`` imports, as absolute dotted names."""
    top = root.name
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            subs = {f"{module}.{a.name}" for a in node.names} & modules
            found.update(subs)
            # `from pkg import sub` imports the submodule; the names of a module import it
            if len(subs) < len(node.names):
                found.add(module)
    return {
        m for m in found if m in modules and m != name and (m == top or m.startswith(top + "."))
    }


def graph(root: Path) -> dict[str, set[str]]:
    files = {module_name(p, root): p for p in root.rglob("*.py")}
    return {name: imports_of(path, root, set(files)) for name, path in files.items()}


def layer(module: str) -> int | None:
    parts = module.split(".")
    return RANK.get(parts[1]) if len(parts) > 1 else None


def upward_imports(edges: dict[str, set[str]]) -> list[str]:
    found = []
    for module, targets in edges.items():
        here = layer(module)
        if here is None:
            continue
        for target in targets:
            there = layer(target)
            if there is None or there > here:
                found.append(f"{module} -> {target}")
    return sorted(found)


def cycles_of(edges: dict[str, set[str]]) -> list[str]:
    colour: dict[str, int] = {}
    found = []

    def visit(node: str, stack: list[str]) -> None:
        colour[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if colour.get(nxt) == 1:
                found.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in colour:
                visit(nxt, stack + [nxt])
        colour[node] = 2

    for node in sorted(edges):
        if node not in colour:
            visit(node, [node])
    return found


def test_every_module_has_a_layer():
    tops = {m.split(".")[1] for m in graph(PACKAGE) if "." in m}
    assert not sorted(tops - set(RANK)), f"modules without a layer in LAYERS: {tops - set(RANK)}"


def test_no_upward_imports():
    found = upward_imports(graph(PACKAGE))
    assert not found, "imports that go up the layers:\n" + "\n".join(found)


def test_no_import_cycles():
    found = cycles_of(graph(PACKAGE))
    assert not found, "import cycles:\n" + "\n".join(found)


@pytest.fixture
def fake_package(tmp_path):
    """A small package named softtwin with one upward import and one cycle."""
    root = tmp_path / "softtwin"
    files = {
        "__init__.py": "",
        "config.py": "",
        "model/__init__.py": "",
        "model/stiffness.py": "def f():\n    from softtwin.sim import simulate\n    return 1\n",
        "sim.py": "from softtwin.model import stiffness\nimport softtwin.grasp\n",
        "grasp.py": "from . import sim\n",
        "envs/batch.py": "from softtwin import sim, config\n",
        "cli/__init__.py": "from softtwin import load_config\n",
    }
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


def test_the_checks_find_a_lazy_upward_import_and_a_cycle(fake_package):
    edges = graph(fake_package)
    assert edges["softtwin.envs.batch"] == {"softtwin.sim", "softtwin.config"}  # submodules
    assert edges["softtwin.cli"] == {"softtwin"}  # a name of the package root
    assert upward_imports(edges) == [
        "softtwin.cli -> softtwin",
        "softtwin.model.stiffness -> softtwin.sim",
    ]
    members = {frozenset(c.split(" -> ")) for c in cycles_of(edges)}
    assert members == {
        frozenset({"softtwin.grasp", "softtwin.sim"}),
        frozenset({"softtwin.sim", "softtwin.model.stiffness"}),
    }
