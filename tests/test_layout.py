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
import re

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


# -- the public boundary: onn_jax and its public modules re-export onn_jax._src

TOP_LEVEL = [
    "CheckpointError",
    "NetworkSpec",
    "ONNParams",
    "PSOHyperparams",
    "SweepResult",
    "TrainConfig",
    "TrainResult",
    "closed_form",
    "enac_natural_gradient",
    "exact_natural_gradient",
    "init_params",
    "natural_gradient_ascent",
    "ravel_params",
    "simulate",
    "sweep",
    "train",
    "unravel_params",
]

# Benchmarks whose subject is internal, so they reach into onn_jax._src: the compiled
# iteration of train without its driver (_problem), the fitness reductions' compile
# variants, the Pallas kernels against XLA. The list may only shrink.
BENCHMARKS_ON_INTERNALS = {
    "_problem.py",
    "bench_fitness_compile.py",
    "bench_ng_kernel.py",
    "bench_simulate.py",
}


def test_the_top_level_is_the_main_path_and_nothing_else():
    import onn_jax as oj

    assert sorted(oj.__all__) == sorted(TOP_LEVEL)
    assert set(oj.MODULES) == {
        name[: -len(".py")] if name.endswith(".py") else name
        for name in os.listdir(os.path.join(ROOT, "onn_jax"))
        if not name.startswith("_") and name != "__pycache__"
    }


def _public_modules():
    import onn_jax as oj

    return ["onn_jax", *(f"onn_jax.{name}" for name in oj.MODULES)]


@pytest.mark.parametrize("module", _public_modules())
def test_each_public_name_is_documented_and_lives_in_src(module):
    import importlib
    import inspect

    mod = importlib.import_module(module)
    assert mod.__doc__, f"{module} has no docstring"
    assert len(set(mod.__all__)) == len(mod.__all__), f"{module}: a name twice"
    for name in mod.__all__:
        assert not name.startswith("_"), f"{module}.{name}"
        value = getattr(mod, name)
        if inspect.isfunction(value) or inspect.isclass(value):
            assert value.__module__.startswith("onn_jax._src"), f"{module}.{name}"
            assert inspect.getdoc(value), f"{module}.{name} has no docstring"


@pytest.mark.parametrize("module", _public_modules()[1:])
def test_public_modules_only_re_export(module):
    # A public module is its docstring, imports from onn_jax._src and __all__: the
    # code lives in one place.
    path = os.path.join(ROOT, *module.split("."))
    path = path + ".py" if os.path.exists(path + ".py") else f"{path}/__init__.py"
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read())
    for node in tree.body[1:]:
        if isinstance(node, ast.ImportFrom):
            assert node.module.startswith("onn_jax._src"), f"{module}: {node.module}"
        else:
            assert isinstance(node, ast.Assign), f"{module}: line {node.lineno}"
            assert [t.id for t in node.targets] == ["__all__"], f"{module}"


def _imports_src(path: str) -> bool:
    with open(path, encoding="utf-8") as f:
        text = f.read()
    if path.endswith(".ipynb"):
        import json

        text = "\n".join("".join(cell["source"]) for cell in json.loads(text)["cells"])
    # An import or a path into it; naming the package in prose is fine.
    return (
        re.search(r"(from|import)\s+onn_jax\._src|onn_jax\._src\.\w", text) is not None
    )


def test_only_the_library_and_its_tests_reach_into_src():
    reaching = set()
    for folder in ("benchmarks", "notebooks", "docs", "experiments"):
        for here, _, files in os.walk(os.path.join(ROOT, folder)):
            for name in files:
                if name.endswith((".py", ".ipynb", ".md")):
                    path = os.path.join(here, name)
                    if _imports_src(path):
                        reaching.add(os.path.relpath(path, ROOT))
    for name in ("README.md", "DEVELOPERS.md"):
        if _imports_src(os.path.join(ROOT, name)):
            reaching.add(name)
    allowed = {os.path.join("benchmarks", name) for name in BENCHMARKS_ON_INTERNALS}
    assert reaching <= allowed, sorted(reaching - allowed)
    assert allowed <= reaching, f"no longer on internals: {sorted(allowed - reaching)}"


def test_importing_onn_jax_loads_neither_mujoco_nor_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, onn_jax; "
        "print(sorted({'mujoco', 'matplotlib'} & set(sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def test_the_command_line_answers_help_and_bad_options_without_jax():
    import subprocess
    import sys

    code = (
        "import contextlib, io, sys\n"
        "from onn_jax.cli import main\n"
        "for argv in (['--help'], ['train', '--help'], ['train', '--bogus']):\n"
        "    with contextlib.redirect_stdout(io.StringIO()), "
        "contextlib.redirect_stderr(io.StringIO()):\n"
        "        code = main(argv)\n"
        "    assert code == (2 if '--bogus' in argv else 0), (argv, code)\n"
        "print(sorted({'jax', 'mujoco'} & set(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"
