"""The analysis of Sections III–IV: Lipschitz constants, horizon constants, tightening, and the
event-trigger rules, computed by the Rust core.

Where the paper writes L_f in (9), (12), (20) and (21), the prediction error propagates through the
prediction model f̂ = f + g (Lemma 1's recursion), so those places use L_f̂ = L_f + L_g: the
functions below take ``lfhat``. Everything works in error coordinates x − r*.

Functions (all raise :class:`~etmpc.InvalidArgumentError` naming the bad argument):

* ``growth(L, j)`` — (Lʲ − 1)/(L − 1), equal to j at L = 1.
* ``lz(lfhat, lv, lc, horizon)`` — L_Z_j of (17), j = 0 … N−1.
* ``tightening_radii(lfhat, eps, horizon)`` — radii of B_j(ε) in (12), j = 0 … N.
* ``tighten_box(x_min, x_max, radius, j)`` — X ∼ B(r): the box shrunk by r on every side.
* ``feasibility_eps_bound(alpha_phi, alpha_v, lv, lfhat, horizon)`` — Lemma 3 (14).
* ``cost_decrease_bound_0`` / ``cost_decrease_bound_j`` — Theorem 1 (15)–(16).
* ``unicycle_state_lipschitz(dt, v_max, delta=0)`` — exact L_f of the unicycle.
* ``quadratic_lipschitz(P, x_min, x_max, reference)`` — Lipschitz constant of ‖x − r‖²_P on a box.
* ``sampled_state_lipschitz(system, ...)`` — max ‖∂f/∂x‖ over a sample, for any system.
* ``sampled_lipschitz(g, Z)`` — the compensator's Lipschitz constant in x estimated on samples
  (tight), beside ``g.lipschitz_bound()`` (global, valid everywhere, loose).

Triggers: :class:`PaperTrigger`, :class:`MeasuredErrorTrigger`, :class:`PeriodicTrigger`, each with
``solved(x_err)`` at a solve and ``check(x_err, e) -> Decision`` once per step.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from . import _core
from .errors import InvalidArgumentError

growth = _core.growth
lz = _core.lz
tightening_radii = _core.tightening_radii
tighten_box = _core.tighten_box
feasibility_eps_bound = _core.feasibility_eps_bound
cost_decrease_bound_0 = _core.cost_decrease_bound_0
cost_decrease_bound_j = _core.cost_decrease_bound_j
unicycle_state_lipschitz = _core.unicycle_state_lipschitz
Decision = _core.Decision
PaperTrigger = _core.PaperTrigger
MeasuredErrorTrigger = _core.MeasuredErrorTrigger
PeriodicTrigger = _core.PeriodicTrigger


@runtime_checkable
class Trigger(Protocol):
    """What :class:`~etmpc.EventTriggeredMPC` needs of an event rule; PaperTrigger,
    MeasuredErrorTrigger and PeriodicTrigger implement it (the periodic one ignores its
    arguments: it counts steps). A rule of your own implements the same three methods."""

    def reset(self) -> None:
        """Forget every solve: the state of a new run."""

    def solved(self, x_err) -> None:
        """A solve happened at this step, with x_err = x − r*."""

    def check(self, x_err, e: float):
        """Decide at this step from x_err = x − r* and the measured prediction error e; returns
        an object with ``solve``, ``rule``, ``lhs``, ``rhs``, ``j`` (a :class:`Decision`)."""


def quadratic_lipschitz(P, x_min, x_max, reference) -> float:
    """Lipschitz constant of V(x) = ‖x − r‖²_P over the box [x_min, x_max]: max ‖2P(x − r)‖,
    attained at a vertex."""
    P = np.ascontiguousarray(np.atleast_2d(np.asarray(P, dtype=np.float64)))
    return _core.quadratic_lipschitz(P, _vec("x_min", x_min), _vec("x_max", x_max), _vec("reference", reference))


def running_cost_lipschitz(Q, R, x_min, x_max, u_min, u_max, reference) -> float:
    """L_c of L(x, u) = ‖x − r‖²_Q + ‖u‖²_R over X × U."""
    Q, R = _square("Q", Q), _square("R", R)
    H = np.zeros((len(Q) + len(R),) * 2)
    H[: len(Q), : len(Q)], H[len(Q) :, len(Q) :] = Q, R
    lo = np.concatenate([_vec("x_min", x_min), _vec("u_min", u_min)])
    hi = np.concatenate([_vec("x_max", x_max), _vec("u_max", u_max)])
    r = np.concatenate([_vec("reference", reference), np.zeros(len(R))])
    return quadratic_lipschitz(H, lo, hi, r)


def cost_alpha_w(Q, R) -> tuple[float, float]:
    """α, w of Assumption 2 for L = ‖x − r‖²_Q + ‖u‖²_R: L ≥ λ_min(diag(Q, R)) ‖(x − r, u)‖²."""
    Q, R = _square("Q", Q), _square("R", R)
    for name, M in (("Q", Q), ("R", R)):
        if not np.allclose(M, M.T):
            raise InvalidArgumentError(f"{name}: must be symmetric")
    lam = min(np.linalg.eigvalsh(Q).min(), np.linalg.eigvalsh(R).min())
    if lam <= 0:
        raise InvalidArgumentError(f"Q: diag(Q, R) must be positive definite for α > 0 (λ_min = {lam:g})")
    return float(lam), 2.0


def sampled_state_lipschitz(
    system, x_min, x_max, u_min, u_max, samples: int = 2000, safety: float = 1.0, seed: int = 0
) -> float:
    """An estimate of L_f: ``safety`` × the largest ‖∂f/∂x‖₂ over ``samples`` uniform points of
    the (finite) box X × U. Works for any object with ``jacobians(x, u) -> (A, B)``.

    A sample can only under-estimate the supremum; ``safety`` > 1 buys margin."""
    if int(samples) < 1:
        raise InvalidArgumentError(f"samples: must be at least 1, got {samples}")
    if not (math.isfinite(safety) and safety >= 1.0):
        raise InvalidArgumentError(f"safety: must be a finite factor >= 1, got {safety}")
    boxes = []
    for lo_name, lo, hi_name, hi in (("x_min", x_min, "x_max", x_max), ("u_min", u_min, "u_max", u_max)):
        lo, hi = _vec(lo_name, lo), _vec(hi_name, hi)
        _check_box(lo_name, lo, hi_name, hi, finite=True)
        boxes.append((lo, hi))
    rng = np.random.default_rng(seed)
    xs = rng.uniform(*boxes[0], size=(int(samples), len(boxes[0][0])))
    us = rng.uniform(*boxes[1], size=(int(samples), len(boxes[1][0])))
    best = max(np.linalg.norm(np.asarray(system.jacobians(x, u)[0], dtype=float), 2) for x, u in zip(xs, us))
    return float(safety * best)


def sampled_lipschitz(
    compensator, samples, n_states: int | None = None, max_pairs: int = 20000, seed: int = 0
) -> float:
    """A sampled Lipschitz constant of the compensator in x, L_g ≈ sup ‖g(x, u) − g(x', u)‖ / ‖x − x'‖,
    over ``samples`` z = (x, u) (l, n + m): the largest of ‖∂g/∂x‖₂ at every sample and of the
    slopes between the samples' states (each pair with one sample's input; at most ``max_pairs``
    pairs, drawn with ``seed``). ``n_states`` defaults to the compensator's number of outputs.

    It is an estimate, not a bound: it holds on the samples and between them, and is far tighter
    than ``compensator.lipschitz_bound()`` (the global bound Σ|αᵢ|·L_k / min scale, which is
    valid everywhere but often 10²–10³× larger and makes L_Z_j astronomical)."""
    Z = np.atleast_2d(np.asarray(samples, dtype=float))
    if Z.ndim != 2 or Z.shape[0] < 2 or not np.all(np.isfinite(Z)):
        raise InvalidArgumentError(f"samples: need a finite (l, n + m) array with l >= 2, got shape {Z.shape}")
    jac0 = np.atleast_2d(compensator.jacobian(Z[0]))
    n = jac0.shape[0] if n_states is None else int(n_states)
    if not (1 <= n < Z.shape[1]):
        raise InvalidArgumentError(f"n_states: must lie in 1 … {Z.shape[1] - 1}, got {n}")
    lg = max(float(np.linalg.norm(np.atleast_2d(compensator.jacobian(z))[:, :n], 2)) for z in Z)
    rng = np.random.default_rng(seed)
    l = Z.shape[0]
    i = rng.integers(0, l, size=min(max_pairs, l * (l - 1)))
    j = rng.integers(0, l, size=i.size)
    keep = np.linalg.norm(Z[i, :n] - Z[j, :n], axis=1) > 0
    i, j = i[keep], j[keep]
    if i.size:
        swapped = np.hstack([Z[j, :n], Z[i, n:]])
        gi = np.asarray(compensator.predict(Z[i])).reshape(i.size, -1)
        gj = np.asarray(compensator.predict(swapped)).reshape(i.size, -1)
        slopes = np.linalg.norm(gi - gj, axis=1) / np.linalg.norm(Z[i, :n] - Z[j, :n], axis=1)
        lg = max(lg, float(slopes.max()))
    return lg


@dataclass(frozen=True)
class Constants:
    """The constants of the analysis, and where each came from (``sources``: "computed",
    "sampled" or "given"). L_Z_j are scaled by ``kappa`` (1 = the unscaled analysis)."""

    lf: float
    lg: float
    lv: float
    lc: float
    alpha: float
    w: float
    horizon: int
    kappa: float = 1.0
    sources: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("lf", "lv", "lc", "alpha", "w", "kappa"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise InvalidArgumentError(f"{name}: must be a finite number, got {v!r}")
        if self.lf <= 0:
            raise InvalidArgumentError(f"lf: must be > 0, got {self.lf}")
        if not (math.isfinite(self.lg) and self.lg >= 0):
            raise InvalidArgumentError(f"lg: must be finite and >= 0, got {self.lg}")
        if self.kappa <= 0:
            raise InvalidArgumentError(f"kappa: must be > 0, got {self.kappa}")
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise InvalidArgumentError(f"horizon: must be an integer >= 1, got {self.horizon}")
        lz(self.lfhat, self.lv, self.lc, int(self.horizon))  # validates lv, lc

    @property
    def lfhat(self) -> float:
        """L_f̂ = L_f + L_g (Remark 1)."""
        return self.lf + self.lg

    @property
    def lz(self) -> np.ndarray:
        """κ · L_Z_j of (17) for j = 0 … N−1, with L_f̂."""
        return self.kappa * lz(self.lfhat, self.lv, self.lc, int(self.horizon))

    def lz_at(self, j: int) -> float:
        if not (0 <= j < self.horizon):
            raise InvalidArgumentError(f"j: must lie in 0 … {self.horizon - 1}, got {j}")
        return float(self.lz[j])

    def radii(self, eps: float) -> np.ndarray:
        """Tightening radii ε (L_f̂ʲ − 1)/(L_f̂ − 1), j = 0 … N (error bound of x̂(k+j|k))."""
        return tightening_radii(self.lfhat, float(eps), int(self.horizon))

    def tightened_box(self, j: int, eps: float, x_min, x_max):
        """X_j = X ∼ B_j(ε) for the prediction step j ∈ 0 … N."""
        if not (0 <= j <= self.horizon):
            raise InvalidArgumentError(f"j: must lie in 0 … {self.horizon}, got {j}")
        return tighten_box(_vec("x_min", x_min), _vec("x_max", x_max), float(self.radii(eps)[j]), int(j))

    def feasibility_eps_bound(self, alpha_phi: float, alpha_v: float) -> float:
        return feasibility_eps_bound(alpha_phi, alpha_v, self.lv, self.lfhat, int(self.horizon))

    def paper_trigger(self, sigma: float, bound: float) -> PaperTrigger:
        """The paper's rule (19)–(21) with these constants and the disturbance bound (ε or γ)."""
        return PaperTrigger(list(self.lz), self.lfhat, self.alpha, self.w, sigma, bound)

    def measured_error_trigger(self, sigma: float, bound: float = 0.0) -> MeasuredErrorTrigger:
        return MeasuredErrorTrigger(list(self.lz), self.lfhat, self.alpha, self.w, sigma, bound)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(lfhat=self.lfhat, lz=self.lz.tolist())
        return d

    @classmethod
    def compute(
        cls,
        system,
        *,
        Q,
        R,
        P,
        x_min,
        x_max,
        u_min,
        u_max,
        reference,
        horizon: int,
        compensator=None,
        kappa: float = 1.0,
        lf: float | None = None,
        lg: float | str | None = None,
        lg_samples=None,
        lv: float | None = None,
        lc: float | None = None,
        alpha: float | None = None,
        w: float | None = None,
        samples: int = 2000,
        safety: float = 1.0,
        seed: int = 0,
    ) -> Constants:
        """Computes every constant not given. L_f: exact for :class:`~etmpc.Unicycle` (over
        |v| ≤ max(|u_min[0]|, |u_max[0]|)), else sampled over the box. L_g: the compensator's
        ``lipschitz_bound()`` (0 without one; valid everywhere, loose), or with ``lg="sampled"``
        :func:`sampled_lipschitz` over ``lg_samples`` (z = (x, u) rows, e.g. the training data;
        an estimate, tight). L_V, L_c over the (finite) boxes; α, w from Q, R."""
        sources = {}
        if lf is None:
            if isinstance(system, _core.Unicycle):
                v_max = max(abs(float(np.asarray(u_min)[0])), abs(float(np.asarray(u_max)[0])))
                lf = unicycle_state_lipschitz(system.dt, v_max, system.delta)
                sources["lf"] = "computed"
            else:
                lf = sampled_state_lipschitz(system, x_min, x_max, u_min, u_max, samples, safety, seed)
                sources["lf"] = "sampled"
        else:
            sources["lf"] = "given"
        if lg == "sampled":
            if compensator is None or lg_samples is None:
                raise InvalidArgumentError("lg: 'sampled' needs compensator= and lg_samples= (z = (x, u) rows)")
            lg = sampled_lipschitz(compensator, lg_samples, n_states=len(np.atleast_1d(reference)))
            sources["lg"] = "sampled"
        elif isinstance(lg, str):
            raise InvalidArgumentError(f"lg: must be a number, None or 'sampled', got {lg!r}")
        elif lg is None:
            lg = 0.0 if compensator is None else float(compensator.lipschitz_bound())
            sources["lg"] = "computed"
        else:
            sources["lg"] = "given"
        if lv is None:
            lv = quadratic_lipschitz(P, x_min, x_max, reference)
            sources["lv"] = "computed"
        else:
            sources["lv"] = "given"
        if lc is None:
            lc = running_cost_lipschitz(Q, R, x_min, x_max, u_min, u_max, reference)
            sources["lc"] = "computed"
        else:
            sources["lc"] = "given"
        if alpha is None or w is None:
            a, ww = cost_alpha_w(Q, R)
            alpha = a if alpha is None else alpha
            w = ww if w is None else w
            sources["alpha_w"] = "computed"
        else:
            sources["alpha_w"] = "given"
        return cls(
            lf=float(lf),
            lg=float(lg),
            lv=float(lv),
            lc=float(lc),
            alpha=float(alpha),
            w=float(w),
            horizon=int(horizon),
            kappa=float(kappa),
            sources=sources,
        )


def _vec(name, v) -> list[float]:
    try:
        arr = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{name}: cannot be converted to floats ({exc})") from None
    return arr.tolist()


def _square(name, M) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, dtype=np.float64))
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise InvalidArgumentError(f"{name}: must be a square matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InvalidArgumentError(f"{name}: contains NaN or infinite values")
    return M


def _check_box(lo_name, lo, hi_name, hi, finite=False):
    if len(lo) != len(hi):
        raise InvalidArgumentError(f"{hi_name}: has {len(hi)} entries but {lo_name} has {len(lo)}")
    for i, (a, b) in enumerate(zip(lo, hi)):
        if math.isnan(a) or math.isnan(b):
            raise InvalidArgumentError(f"{lo_name if math.isnan(a) else hi_name}: entry {i} is NaN")
        if a > b:
            raise InvalidArgumentError(f"{lo_name}: entry {i} is {a}, above {hi_name}[{i}] = {b}")
        if finite and not (math.isfinite(a) and math.isfinite(b)):
            raise InvalidArgumentError(f"{lo_name}: entry {i} is infinite; sampling needs a bounded box")
