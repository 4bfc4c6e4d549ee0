"""The docstring examples of the installed package, run as doctests (so they stay true)."""

import doctest
import importlib
import pkgutil

import pytest

import etmpc

# subpackages included (etmpc.experiments.*)
MODULES = ["etmpc"] + sorted(
    m.name for m in pkgutil.walk_packages(etmpc.__path__, "etmpc.") if not m.name.endswith("_core")
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} doctest examples in {name} failed"


def test_the_documented_modules_have_examples():
    # A negative control: the collection above must find the examples that exist.
    attempted = {name: doctest.testmod(importlib.import_module(name)).attempted for name in MODULES}
    assert attempted["etmpc.lssvr"] >= 2 and sum(attempted.values()) >= 10, attempted
    assert attempted["etmpc.experiments.paper"] >= 2 and attempted["etmpc.experiments.tradeoff"] >= 2, attempted
