"""The Examples sections of every dynmtf module, run as doctests.

Collected here rather than by ``--doctest-modules`` on the folders: the subpackages live
in top-level folders mapped into the ``dynmtf`` namespace, so the modules must be imported
by their ``dynmtf.*`` names for their relative imports to resolve.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import dynmtf

MODULES = [
    "dynmtf",
    "dynmtf.blas",
    "dynmtf.jit",
    *sorted(
        info.name
        for sub in ("bench", "io", "mtf", "restore", "cli")
        for info in pkgutil.walk_packages(
            importlib.import_module(f"dynmtf.{sub}").__path__, prefix=f"dynmtf.{sub}."
        )
    ),
]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def test_every_subpackage_is_found():
    assert {
        "dynmtf.io.read",
        "dynmtf.mtf.series",
        "dynmtf.restore.wiener",
        "dynmtf.cli.batch",
    } <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, capsys):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in finder.find(module, name):  # globals: a copy of the module's
        runner.run(test)
    result = runner.summarize(verbose=False)
    report = capsys.readouterr().out
    assert result.failed == 0, report


def _public(name):
    module = importlib.import_module(name)
    for attr in getattr(module, "__all__", ()):
        obj = getattr(module, attr, None)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == name:
            yield attr, obj


@pytest.mark.parametrize("name", MODULES)
def test_public_names_carry_numpydoc_sections(name):
    """Every function and class a module exports has an Examples section, and every
    function with parameters a Parameters section (the project's documentation rule)."""
    lacking = []
    for attr, obj in _public(name):
        doc = inspect.getdoc(obj) or ""
        if "Examples\n--------" not in doc:
            lacking.append(f"{attr}: Examples")
        if inspect.isfunction(obj) and inspect.signature(obj).parameters:
            if "Parameters\n----------" not in doc:
                lacking.append(f"{attr}: Parameters")
    assert not lacking, lacking


def test_top_level_names_load_lazily():
    import subprocess
    import sys

    code = (
        "import sys, dynmtf; assert 'dynmtf.restore' not in sys.modules; "
        "assert dynmtf.Motion is dynmtf.mtf.Motion; assert callable(dynmtf.deconvolve); "
        "print(dynmtf.__version__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == dynmtf.__version__
