"""Deprecated: moved to :mod:`etmpc.experiments.paper`; this alias stays for one release.

``from etmpc import paper`` and ``etmpc.paper.<name>`` still give the objects of
:mod:`etmpc.experiments.paper`; import ``from etmpc.experiments import paper`` instead.
"""

from typing import Any

from .experiments import paper as _moved


def __getattr__(name: str) -> Any:
    return getattr(_moved, name)


def __dir__() -> list[str]:
    return dir(_moved)
