"""Deprecated: moved to :mod:`etmpc.experiments.sweep`; this alias stays for one release.

``from etmpc import sweep`` and ``etmpc.sweep.<name>`` still give the objects of
:mod:`etmpc.experiments.sweep`; import ``from etmpc.experiments import sweep`` instead.
"""

from typing import Any

from .experiments import sweep as _moved


def __getattr__(name: str) -> Any:
    return getattr(_moved, name)


def __dir__() -> list[str]:
    return dir(_moved)
