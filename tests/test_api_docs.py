"""The public API is listed once (``__all__``) and every public function and class documents its
parameters in numpydoc form (python-control's style).

A public module is every module of the package whose name has no leading underscore; its public
names are its ``__all__``, which must exist and name only things the module defines or a
subpackage's ``__init__`` re-exports. A function's docstring must have a ``Parameters`` section
naming each of its parameters (Gymnasium environments may use their ``## Arguments`` section
instead); a class's docstring must name the parameters of its constructor in ``Parameters`` or
``Attributes``, except pydantic models, whose fields are documented in docs/model.md.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pydantic
import pytest

import softtwin

SKIP_MODULES = {"softtwin.cli"}  # the command line documents itself through --help
MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(softtwin.__path__, "softtwin.")
    if not any(part.startswith("_") for part in m.name.split("."))
    and not any(m.name == s or m.name.startswith(s + ".") for s in SKIP_MODULES)
)
SECTION = re.compile(r"^\s*(Parameters|Attributes|Other Parameters)\s*\n\s*-{3,}\s*$", re.M)
ARGUMENTS = re.compile(r"^\s*#+\s*Arguments\s*$", re.M)


def documented_names(doc: str) -> set[str]:
    """Names listed in the docstring's Parameters/Attributes sections (or ``## Arguments``)."""
    names: set[str] = set()
    for match in SECTION.finditer(doc):
        body = doc[match.end() :]
        end = re.search(r"^\s*\w[\w ]*\n\s*-{3,}\s*$", body, re.M)  # the next section
        for line in (body[: end.start()] if end else body).splitlines():
            head = re.match(r"^([*\w][\w, *]*?)\s*(:|$)", line)  # "name : type", unindented
            if head:
                names.update(n.strip().lstrip("*") for n in head.group(1).split(","))
    for match in ARGUMENTS.finditer(doc):
        body = doc[match.end() :]
        end = re.search(r"^\s*#+ ", body, re.M)
        names.update(re.findall(r"`+(\w+)", body[: end.start()] if end else body))
    return {n for n in names if n}


def parameters(fn) -> list[str]:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return []
    return [
        p.name
        for p in sig.parameters.values()
        if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]


def public_objects():
    for name in MODULES:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            yield name, attr, getattr(module, attr, None)


@pytest.mark.parametrize("name", MODULES)
def test_every_public_module_lists_its_api(name):
    module = importlib.import_module(name)
    assert module.__doc__ and module.__doc__.strip(), f"{name}: no module docstring"
    assert hasattr(module, "__all__"), f"{name}: no __all__"
    missing = [a for a in module.__all__ if not hasattr(module, a)]
    assert not missing, f"{name}.__all__ names what it does not have: {missing}"


def test_the_package_root_lists_each_name_once():
    assert len(softtwin.__all__) == len(set(softtwin.__all__))
    for name in softtwin.__all__:
        assert getattr(softtwin, name) is not None


def test_every_public_function_and_class_documents_its_parameters():
    problems = []
    for module, attr, obj in public_objects():
        where = f"{module}.{attr}"
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        if obj.__module__ != module and not module.endswith(obj.__module__.rpartition(".")[2]):
            continue  # a re-export: checked where it is defined
        doc = inspect.getdoc(obj) or ""
        if not doc.strip():
            problems.append(f"{where}: no docstring")
            continue
        if inspect.isclass(obj):
            if issubclass(obj, pydantic.BaseModel) or issubclass(obj, BaseException):
                continue
            own_init = "__init__" in vars(obj) or _is_dataclass(obj)
            wanted = parameters(obj.__init__) if own_init else []
        else:
            wanted = parameters(obj)
        if not wanted:
            continue
        listed = documented_names(doc)
        missing = [p for p in wanted if p not in listed]
        if missing:
            problems.append(f"{where}: parameters not documented: {missing}")
    assert not problems, "\n".join(problems)


def _is_dataclass(cls) -> bool:
    return hasattr(cls, "__dataclass_fields__")


def test_the_docs_check_fails_on_an_undocumented_parameter():
    def good(speed, *, samples=1):
        """Do it.

        Parameters
        ----------
        speed : float
            Motor speed, rad/s.
        samples : int, optional
            How many.
        """

    def bad(speed, samples=1):
        """Do it.

        Parameters
        ----------
        speed : float
            Motor speed, rad/s.
        """

    assert set(parameters(good)) <= documented_names(inspect.getdoc(good))
    assert "samples" not in documented_names(inspect.getdoc(bad))


def test_the_type_checkers_view_of_the_root_matches_its_lazy_names():
    """The TYPE_CHECKING imports of softtwin/__init__.py name exactly the lazily loaded API."""
    import ast
    from pathlib import Path

    tree = ast.parse(Path(softtwin.__file__).read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.dump(n))
    typed = {
        (node.module, alias.name)
        for node in ast.walk(block)
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    lazy = {(f"softtwin.{module}", name) for name, module in softtwin._LAZY.items()}
    assert typed == lazy


def test_the_package_ships_its_type_marker():
    from importlib import resources

    assert resources.files("softtwin").joinpath("py.typed").is_file()
