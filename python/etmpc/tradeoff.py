"""Deprecated: moved to :mod:`etmpc.experiments.tradeoff`; this alias stays for one release.

``from etmpc import tradeoff`` and ``etmpc.tradeoff.<name>`` still give the objects of
:mod:`etmpc.experiments.tradeoff`; import ``from etmpc.experiments import tradeoff`` instead.
"""

from typing import Any

from .experiments import tradeoff as _moved


def __getattr__(name: str) -> Any:
    return getattr(_moved, name)


def __dir__() -> list[str]:
    return dir(_moved)
