"""The code's shape: no module reaches into another's private names, and none is
longer than 600 lines.

A name with a leading underscore is its module's own; the library, its benchmarks and
its tests use only public names of other modules (``NamedTuple``'s ``_replace``,
``_fields``, ``_asdict`` and ``_make`` are public API despite the underscore). Checked
on the syntax tree: ``from onn_jax.x import _y`` and ``alias._y`` where ``alias`` is
bound to an ``onn_jax`` module or a name imported from one.
"""

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FOLDERS = ("onn_jax", "benchmarks", "tests")
NAMEDTUPLE_API = {"_replace", "_fields", "_asdict", "_make"}


def _private(name: str) -> bool:
    dunder = name.startswith("__") and name.endswith("__")
    return name.startswith("_") and not dunder and name not in NAMEDTUPLE_API


def private_uses(source: str) -> list[tuple[int, str]]:
    """``(line, use)`` of every private name of an ``onn_jax`` module in ``source``."""
    tree = ast.parse(source)
    bound, found = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "onn_jax":
                    bound.add(alias.asname or "onn_jax")
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
            "onn_jax"
        ):
            for alias in node.names:
                if _private(alias.name):
                    found.append(
                        (node.lineno, f"from {node.module} import {alias.name}")
                    )
                bound.add(alias.asname or alias.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in bound:
                found.append((node.lineno, ast.unparse(node)))
    return sorted(found)


def _sources():
    for folder in FOLDERS:
        for here, _, files in os.walk(os.path.join(ROOT, folder)):
            for name in sorted(files):
                if name.endswith(".py"):
                    yield os.path.relpath(os.path.join(here, name), ROOT)


def test_the_checker_finds_private_uses():
    source = (
        "import onn_jax as oj\nfrom onn_jax import training as tr\n"
        "from onn_jax.network import _x, y\n"
        "a = oj.network._closed_form(1)\nb = tr._pack\nc = y._z\n"
        "d = state._replace(v=1)\ne = other._hidden\n"
    )
    uses = [use for _, use in private_uses(source)]
    assert uses == [
        "from onn_jax.network import _x",
        "oj.network._closed_form",
        "tr._pack",
        "y._z",
    ]


@pytest.mark.parametrize("path", list(_sources()))
def test_no_module_imports_another_modules_private_names(path):
    with open(os.path.join(ROOT, path), encoding="utf-8") as f:
        uses = private_uses(f.read())
    assert not uses, f"{path}: " + "; ".join(f"line {n}: {u}" for n, u in uses)


# A module a reader can hold at once: none of the library's is longer.
MAX_LINES = 600


def test_no_library_module_is_longer_than_a_reader_can_hold():
    long = {}
    for path in _sources():
        if path.startswith("onn_jax" + os.sep):
            with open(os.path.join(ROOT, path), encoding="utf-8") as f:
                lines = sum(1 for _ in f)
            if lines > MAX_LINES:
                long[path] = lines
    assert not long, f"over {MAX_LINES} lines: {long}"
