"""The experiments behind the command line, apart from the library they use.

* :mod:`etmpc.experiments.paper`: the paper's Section VI and Fig. 1 (``etmpc paper``), and the
  paper's set-up (:class:`~etmpc.experiments.paper.Setting`, :func:`~etmpc.experiments.paper.mpc`)
  that the tests and benches share;
* :mod:`etmpc.experiments.tradeoff`: closed-loop cost against solves over κ and σ
  (``etmpc tradeoff``);
* :mod:`etmpc.experiments.sweep`: the four controllers over δ and random start/goal pairs
  (``etmpc sweep``);
* :mod:`etmpc.experiments.demo`: the compensator alone on the paper's disturbance (``etmpc demo``).

The trade-off and the sweep run their tasks through one executor (``_engine``: in this process,
a local pool, any ``concurrent.futures.Executor`` or a Dask cluster). ``etmpc.paper``,
``etmpc.tradeoff``, ``etmpc.sweep`` and ``etmpc.demo``, where these modules used to be, are
deprecated aliases for one release.
"""

from . import demo, paper, sweep, tradeoff

__all__ = ["paper", "tradeoff", "sweep", "demo"]
