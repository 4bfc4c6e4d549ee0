"""Deprecated: moved to :mod:`etmpc.experiments.demo`; this alias stays for one release.

``from etmpc import demo`` and ``etmpc.demo.<name>`` still give the objects of
:mod:`etmpc.experiments.demo`; import ``from etmpc.experiments import demo`` instead.
"""

from typing import Any

from .experiments import demo as _moved


def __getattr__(name: str) -> Any:
    return getattr(_moved, name)


def __dir__() -> list[str]:
    return dir(_moved)
