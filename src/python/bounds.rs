//! Bindings of the bounds of Sections III–IV and the trigger rules.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::{bounds_err, count, real, shape2, values2};
use crate::bounds::{self, Decision, SafetyStep, Threshold, TriggerParams};

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(growth, m)?)?;
    m.add_function(wrap_pyfunction!(lz, m)?)?;
    m.add_function(wrap_pyfunction!(tightening_radii, m)?)?;
    m.add_function(wrap_pyfunction!(tighten_box, m)?)?;
    m.add_function(wrap_pyfunction!(feasibility_eps_bound, m)?)?;
    m.add_function(wrap_pyfunction!(cost_decrease_bound_0, m)?)?;
    m.add_function(wrap_pyfunction!(cost_decrease_bound_j, m)?)?;
    m.add_function(wrap_pyfunction!(unicycle_state_lipschitz, m)?)?;
    m.add_function(wrap_pyfunction!(quadratic_lipschitz, m)?)?;
    m.add_class::<PyDecision>()?;
    m.add_class::<PyPaperTrigger>()?;
    m.add_class::<PyMeasuredErrorTrigger>()?;
    m.add_class::<PyPeriodicTrigger>()?;
    m.add_class::<PySafetyRule>()
}

// Scalars arrive as Python objects so that a wrong type or a negative count is named (`count`,
// `real`) instead of pyo3's unnamed TypeError / OverflowError.

/// The error-growth factor (Lʲ − 1)/(L − 1) = Σᵢ Lⁱ (i = 0 … j−1) of Lemma 1 and (12).
///
/// Equal to j at L = 1 and computed without cancellation near it.
///
/// Parameters
/// ----------
/// l : float
///     The Lipschitz constant L ≥ 0 (L_f̂ in etmpc's use).
/// j : int
///     The number of steps, j ≥ 0.
///
/// Returns
/// -------
/// float
///     (Lʲ − 1)/(L − 1); 0 at j = 0, j at L = 1.
///
/// Raises
/// ------
/// InvalidArgumentError
///     L negative or not finite, j negative, or Lʲ overflowing.
#[pyfunction]
fn growth(l: &Bound<'_, PyAny>, j: &Bound<'_, PyAny>) -> PyResult<f64> {
    bounds::checked_growth(real("l", l)?, count("j", j)?).map_err(bounds_err)
}

/// The constants L_Z_j of (17): L_V L_f̂^(N−1−j) + L_c (L_f̂^(N−1−j) − 1)/(L_f̂ − 1).
///
/// They weigh the prediction error in Theorem 1's cost-decrease bounds and so in the trigger
/// rules (19)–(21). `etmpc.Constants.lz` is this scaled by κ.
///
/// Parameters
/// ----------
/// lfhat : float
///     L_f̂ = L_f + L_g, the Lipschitz constant of the prediction model in x (> 0).
/// lv : float
///     L_V, the Lipschitz constant of the terminal cost over the state box (≥ 0).
/// lc : float
///     L_c, the Lipschitz constant of the running cost over X × U (≥ 0).
/// horizon : int
///     N ≥ 1.
///
/// Returns
/// -------
/// numpy.ndarray, shape (N,)
///     L_Z_0 … L_Z_(N−1), decreasing in j.
///
/// Raises
/// ------
/// InvalidArgumentError
///     A constant negative or not finite, N = 0, or L_f̂^(N−1) overflowing.
#[pyfunction]
fn lz<'py>(
    py: Python<'py>,
    lfhat: &Bound<'py, PyAny>,
    lv: &Bound<'py, PyAny>,
    lc: &Bound<'py, PyAny>,
    horizon: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (lfhat, lv, lc, horizon) = (real("lfhat", lfhat)?, real("lv", lv)?, real("lc", lc)?, count("horizon", horizon)?);
    Ok(bounds::lz(lfhat, lv, lc, horizon).map_err(bounds_err)?.into_pyarray(py))
}

/// The radii of the balls B_j(ε) of (12): r_j = ε (L_f̂ʲ − 1)/(L_f̂ − 1) for j = 0 … N.
///
/// By Lemma 1 (with L_f̂, see the design notes) r_j bounds the error of the j-step prediction
/// x̂(k+j|k) when every one-step error is at most ε; the state box of step j shrinks by r_j.
///
/// Parameters
/// ----------
/// lfhat : float
///     L_f̂ > 0.
/// eps : float
///     ε ≥ 0, the bound on the one-step error of the prediction model (state units).
/// horizon : int
///     N ≥ 1.
///
/// Returns
/// -------
/// numpy.ndarray, shape (N+1,)
///     r_0 = 0, r_1 = ε, … r_N (state units).
///
/// Raises
/// ------
/// InvalidArgumentError
///     A negative or non-finite argument, N = 0, or an overflowing radius.
#[pyfunction]
fn tightening_radii<'py>(
    py: Python<'py>,
    lfhat: &Bound<'py, PyAny>,
    eps: &Bound<'py, PyAny>,
    horizon: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (lfhat, eps, horizon) = (real("lfhat", lfhat)?, real("eps", eps)?, count("horizon", horizon)?);
    Ok(bounds::tightening_radii(lfhat, eps, horizon).map_err(bounds_err)?.into_pyarray(py))
}

/// X ∼ B(r), the Pontryagin difference of a box and a Euclidean ball: the box shrunk by r on
/// every side (the tightened set X_j of (12) for r = r_j).
///
/// Parameters
/// ----------
/// x_min, x_max : sequence of float, length n
///     The box; ±inf bounds stay infinite.
/// radius : float
///     r ≥ 0 (state units).
/// j : int
///     The prediction step, used in the error message only.
///
/// Returns
/// -------
/// tuple of (list of float, list of float)
///     The shrunk lower and upper bounds.
///
/// Raises
/// ------
/// InvalidArgumentError
///     The box is malformed, r is negative, or the shrunk box is empty (the message names j and
///     the dimension).
#[pyfunction]
fn tighten_box(x_min: Vec<f64>, x_max: Vec<f64>, radius: &Bound<'_, PyAny>, j: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<f64>)> {
    bounds::tighten_box(&x_min, &x_max, real("radius", radius)?, count("j", j)?).map_err(bounds_err)
}

/// Lemma 3 (14): the largest ε for which the optimal control problem stays feasible,
/// (α_Φ − α_v) / (L_V L_f̂^(N−1)).
///
/// Parameters
/// ----------
/// alpha_phi : float
///     α_Φ, the level of the set Φ = {V ≤ α_Φ} of Assumption 3 (> alpha_v).
/// alpha_v : float
///     α_v ≥ 0, the level of the terminal set X_f = {V ≤ α_v}.
/// lv : float
///     L_V > 0.
/// lfhat : float
///     L_f̂ > 0.
/// horizon : int
///     N ≥ 1.
///
/// Returns
/// -------
/// float
///     The bound on ε (state units).
///
/// Raises
/// ------
/// InvalidArgumentError
///     alpha_phi ≤ alpha_v, a non-positive constant, or an overflowing denominator.
#[pyfunction]
fn feasibility_eps_bound(
    alpha_phi: &Bound<'_, PyAny>,
    alpha_v: &Bound<'_, PyAny>,
    lv: &Bound<'_, PyAny>,
    lfhat: &Bound<'_, PyAny>,
    horizon: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    let (alpha_phi, alpha_v) = (real("alpha_phi", alpha_phi)?, real("alpha_v", alpha_v)?);
    let (lv, lfhat, horizon) = (real("lv", lv)?, real("lfhat", lfhat)?, count("horizon", horizon)?);
    bounds::feasibility_eps_bound(alpha_phi, alpha_v, lv, lfhat, horizon).map_err(bounds_err)
}

/// Theorem 1 (15): ΔJ₀ ≤ L_Z₀ e(k|k−1) − α ‖x_(k−1)‖^w, the bound on the cost change one
/// step after a solve (x in error coordinates x − r*).
///
/// Parameters
/// ----------
/// lz0 : float
///     L_Z_0 ≥ 0.
/// e : float
///     The measured one-step prediction error e(k|k−1) ≥ 0.
/// alpha, w : float
///     α > 0 and w ≥ 1 of Assumption 2.
/// x_prev_norm : float
///     ‖x_(k−1) − r*‖ ≥ 0.
///
/// Returns
/// -------
/// float
///     The right-hand side of (15); negative means the cost is guaranteed to decrease.
#[pyfunction]
fn cost_decrease_bound_0(lz0: f64, e: f64, alpha: f64, w: f64, x_prev_norm: f64) -> PyResult<f64> {
    bounds::cost_decrease_bound_0(lz0, e, alpha, w, x_prev_norm).map_err(bounds_err)
}

/// Theorem 1 (16): ΔJ_j ≤ L_Z_j (L_f̂ʲ − 1)/(L_f̂ − 1) ε − α Σᵢ ‖x_(k+j−i)‖^w, the bound on the
/// cost change j steps after the first step past a solve.
///
/// Parameters
/// ----------
/// lzj : float
///     L_Z_j ≥ 0.
/// lfhat : float
///     L_f̂ > 0.
/// eps : float
///     ε ≥ 0.
/// alpha, w : float
///     α > 0 and w ≥ 1 of Assumption 2.
/// norms : sequence of float, length j + 1
///     ‖x_k − r*‖ … ‖x_(k+j) − r*‖; their count sets j.
///
/// Returns
/// -------
/// float
///     The right-hand side of (16).
#[pyfunction]
fn cost_decrease_bound_j(lzj: f64, lfhat: f64, eps: f64, alpha: f64, w: f64, norms: Vec<f64>) -> PyResult<f64> {
    bounds::cost_decrease_bound_j(lzj, lfhat, eps, alpha, w, &norms).map_err(bounds_err)
}

/// The exact state-Lipschitz constant L_f of the unicycle x⁺ = x + T [(1 + δ) v cos θ, v sin θ, ω]
/// over |v| ≤ v_max: (s + √(s² + 4))/2 with s = T v_max max(|1 + δ|, 1), the spectral norm of
/// ∂f/∂x at the worst heading.
///
/// Parameters
/// ----------
/// dt : float
///     The sample time T > 0 (seconds).
/// v_max : float
///     The largest |v| ≥ 0 (length units per second).
/// delta : float, default 0
///     The plant's δ (0: the nominal model).
///
/// Returns
/// -------
/// float
///     L_f ≥ 1.
#[pyfunction]
#[pyo3(signature = (dt, v_max, delta=0.0))]
fn unicycle_state_lipschitz(dt: f64, v_max: f64, delta: f64) -> PyResult<f64> {
    crate::systems::Unicycle::new(dt, delta).and_then(|u| u.state_lipschitz(v_max)).map_err(bounds_err)
}

/// The Lipschitz constant of ‖x − r‖²_P over a finite box: max ‖2P(x − r)‖, attained at a
/// vertex (all 2ⁿ are checked, n ≤ 24). `etmpc.bounds.quadratic_lipschitz` wraps it.
///
/// Parameters
/// ----------
/// p : numpy.ndarray, shape (n, n)
///     A symmetric float64 matrix P.
/// x_min, x_max : sequence of float, length n
///     The box (finite).
/// reference : sequence of float, length n
///     r.
///
/// Returns
/// -------
/// float
///     The constant.
#[pyfunction]
fn quadratic_lipschitz(p: PyReadonlyArray2<'_, f64>, x_min: Vec<f64>, x_max: Vec<f64>, reference: Vec<f64>) -> PyResult<f64> {
    let (r, c) = shape2(&p);
    if r != c {
        return Err(bounds_err(crate::error::BoundsError::InvalidArgument { arg: "P", reason: format!("must be square, got {r}×{c}") }));
    }
    bounds::quadratic_lipschitz(&values2(&p), &x_min, &x_max, &reference).map_err(bounds_err)
}

/// A trigger's verdict, with the two sides of the inequality that decided it.
///
/// Returned by the triggers' `check`. `solve` is `lhs > rhs` for an inequality; a forced solve
/// (the first step, a lapsed horizon, a periodic solve) has NaN sides. `etmpc.SafetyDecision`
/// has the same fields for the safety rule's solves.
#[pyclass(module = "etmpc._core", name = "Decision", frozen)]
pub(crate) struct PyDecision {
    inner: Decision,
}

#[pymethods]
impl PyDecision {
    /// Whether to solve the optimal control problem at this step.
    #[getter]
    fn solve(&self) -> bool {
        self.inner.solve
    }
    /// The inequality that decided: "eq19", "eq20", "eq21", "measured_error", "horizon_lapse",
    /// "periodic" or "initial".
    #[getter]
    fn rule(&self) -> &'static str {
        self.inner.rule.name()
    }
    /// The rule's index j: steps since the last solve, minus one (0 at the first step after it).
    #[getter]
    fn j(&self) -> usize {
        self.inner.j
    }
    /// Left-hand side of the inequality (the bound on the cost increase; NaN where none applies).
    #[getter]
    fn lhs(&self) -> f64 {
        self.inner.lhs
    }
    /// Right-hand side of the inequality (σ times the guaranteed decrease; NaN where none applies).
    #[getter]
    fn rhs(&self) -> f64 {
        self.inner.rhs
    }
    fn __repr__(&self) -> String {
        let d = &self.inner;
        format!(
            "Decision(solve={}, rule={:?}, j={}, lhs={:.6e}, rhs={:.6e})",
            if d.solve { "True" } else { "False" },
            d.rule.name(),
            d.j,
            d.lhs,
            d.rhs
        )
    }
}

fn params(lz: Vec<f64>, lfhat: f64, alpha: f64, w: f64, sigma: f64, bound: f64, quiet: bool) -> TriggerParams {
    TriggerParams { lz, lfhat, alpha, w, sigma, bound, quiet, quiet_limit: f64::INFINITY, terminal_radius: 0.0 }
}

macro_rules! bound_trigger {
    ($(#[$doc:meta])* $py:ident, $rust:ty, $name:literal) => {
        $(#[$doc])*
        #[pyclass(module = "etmpc._core", name = $name)]
        pub(crate) struct $py {
            inner: $rust,
        }

        #[pymethods]
        impl $py {
            #[new]
            #[pyo3(signature = (lz, lfhat, alpha, w, sigma, bound, quiet=true))]
            fn new(lz: Vec<f64>, lfhat: f64, alpha: f64, w: f64, sigma: f64, bound: f64, quiet: bool) -> PyResult<Self> {
                Ok(Self { inner: <$rust>::new(params(lz, lfhat, alpha, w, sigma, bound, quiet)).map_err(bounds_err)? })
            }
            /// Forgets every solve and restores the initial bound: the state of a new run.
            fn reset(&mut self) {
                self.inner.reset();
            }
            /// Records a solve at this step.
            ///
            /// Parameters
            /// ----------
            /// x_err : sequence of float, length n
            ///     x − r* at the solve.
            fn solved(&mut self, x_err: Vec<f64>) -> PyResult<()> {
                self.inner.solved(&x_err).map_err(bounds_err)
            }
            /// Decides whether to solve at this step; call it once per step, and `solved` when a
            /// solve follows.
            ///
            /// Parameters
            /// ----------
            /// x_err : sequence of float, length n
            ///     x − r* at this step.
            /// e : float
            ///     The measured prediction error ‖x − x̂(k|s)‖ ≥ 0 of the plan in force.
            ///
            /// Returns
            /// -------
            /// Decision
            ///     The rule that decided, both sides of its inequality, and whether to solve.
            fn check(&mut self, x_err: Vec<f64>, e: f64) -> PyResult<PyDecision> {
                Ok(PyDecision { inner: self.inner.check(&x_err, e).map_err(bounds_err)? })
            }
            /// The horizon N (the length of `lz`): at j = N the plan has lapsed and a solve is forced
            /// outside ``lapse_radius``.
            #[getter]
            fn horizon(&self) -> usize {
                self.inner.params().horizon()
            }
            /// L_Z_0 … L_Z_(N−1) of (17), as given (already scaled by κ).
            #[getter]
            fn lz(&self) -> Vec<f64> {
                self.inner.params().lz.clone()
            }
            /// L_f̂, the Lipschitz constant of the prediction model in x.
            #[getter]
            fn lfhat(&self) -> f64 {
                self.inner.params().lfhat
            }
            /// α of Assumption 2 (L(x, u) ≥ α‖(x, u)‖^w).
            #[getter]
            fn alpha(&self) -> f64 {
                self.inner.params().alpha
            }
            /// w of Assumption 2.
            #[getter]
            fn w(&self) -> f64 {
                self.inner.params().w
            }
            /// σ ∈ (0, 1): the share of the guaranteed cost decrease the error may use up.
            #[getter]
            fn sigma(&self) -> f64 {
                self.inner.params().sigma
            }
            /// The disturbance bound (ε or γ); settable, e.g. as ε is re-estimated.
            #[getter]
            fn bound(&self) -> f64 {
                self.inner.params().bound
            }
            #[setter]
            fn set_bound(&mut self, bound: f64) -> PyResult<()> {
                self.inner.set_bound(bound).map_err(bounds_err)
            }
            /// Whether the trigger stays quiet within ρ(bound) of r* (rule "quiet").
            #[getter]
            fn quiet(&self) -> bool {
                self.inner.params().quiet
            }
            /// ρ = (L_Z_0 · bound / (σ α))^(1/w), the quiet region's radius around r* for the
            /// bound in force (0 with ``quiet=False``, or where ρ passes ``quiet_limit``).
            #[getter]
            fn quiet_radius(&self) -> f64 {
                self.inner.params().quiet_radius()
            }
            /// The largest quiet radius that counts: the distance from r* to the boundary of the
            /// box the constants hold on (``EventTriggeredMPC.reset`` sets it; inf: none). Where
            /// ρ is larger, Theorem 1's neighbourhood leaves that box, the guarantee is void and
            /// the rules decide.
            #[getter]
            fn quiet_limit(&self) -> f64 {
                self.inner.params().quiet_limit
            }
            #[setter]
            fn set_quiet_limit(&mut self, limit: f64) -> PyResult<()> {
                self.inner.set_quiet_limit(limit).map_err(bounds_err)
            }
            /// The radius around r* within which the terminal controller h holds the state (0: none
            /// known; ``EventTriggeredMPC.reset`` sets it from its ``terminal_radius``). A horizon
            /// lapse is quiet within ``lapse_radius``, which it caps.
            #[getter]
            fn terminal_radius(&self) -> f64 {
                self.inner.params().terminal_radius
            }
            #[setter]
            fn set_terminal_radius(&mut self, radius: f64) -> PyResult<()> {
                self.inner.set_terminal_radius(radius).map_err(bounds_err)
            }
            /// The radius within which a horizon lapse is quiet: min(ρ · growth(N)^(1/w),
            /// ``quiet_limit``, ``terminal_radius``), at least ρ (0 where the quiet region is off
            /// or void). growth(N) = (L_f̂ᴺ − 1)/(L_f̂ − 1) is the prediction error Lemma 1 allows
            /// over a plan, in units of the bound.
            #[getter]
            fn lapse_radius(&self) -> f64 {
                self.inner.params().lapse_radius()
            }
        }
    };
}

bound_trigger!(
    /// The paper's triggering rule, exactly as written: (19) at the first step after a solve, (20)
    /// and (21) after that, a forced solve when the horizon lapses.
    ///
    /// With the last solve at step s, `check` at step s + 1 + j compares (x in error coordinates
    /// x − r*):
    ///
    /// * j = 0, rule "eq19": L_Z_0 e ≤ σ α ‖x_s‖^w, with e the measured one-step error;
    /// * 1 ≤ j ≤ N − 1, rule "eq20": L_Z_j (L_f̂ʲ − 1)/(L_f̂ − 1) `bound` ≤ σ α Σ ‖x_t‖^w over the
    ///   steps since the solve, and rule "eq21": the increase of that left side from j − 1 to j
    ///   against σ α ‖x_(s+1)‖^w;
    /// * j ≥ N, rule "horizon_lapse": a solve is forced, unless ‖x − r*‖ ≤ ``lapse_radius``
    ///   (then rule "quiet": h goes on);
    /// * at any j, rule "quiet" (no solve): ‖x − r*‖ ≤ ρ = (L_Z_0 `bound` / (σ α))^(1/w), where
    ///   (19) fails for every error of size `bound` and (15) promises no decrease of the cost,
    ///   solve or not, while e ≤ (L_f̂^(j+1) − 1)/(L_f̂ − 1) `bound` (Lemma 1): the trigger does not
    ///   fire on the model's own error at rest (sides: ‖x − r*‖ and ρ).
    ///
    /// A solve is due when a left side exceeds its right side. The first check of a run (no solve
    /// yet) returns rule "initial". (20)–(21) use the disturbance bound, not the measured error, so
    /// a learned model with a small ε (`bound`) triggers less than the nominal one with γ.
    ///
    /// Parameters
    /// ----------
    /// lz : sequence of float, length N
    ///     L_Z_0 … L_Z_(N−1) of (17), scaled by κ (see `etmpc.Constants.lz`).
    /// lfhat : float
    ///     L_f̂ > 0 (the paper writes L_f in (20)–(21); see the design notes).
    /// alpha : float
    ///     α > 0 of Assumption 2.
    /// w : float
    ///     w ≥ 1 of Assumption 2.
    /// sigma : float
    ///     σ ∈ (0, 1).
    /// bound : float
    ///     The disturbance bound ≥ 0: ε for the learned model, γ for the nominal one (state
    ///     units). `EventTriggeredMPC` sets it to its ε estimate at every step when it learns.
    /// quiet : bool, default True
    ///     Stay quiet within ρ of r*; False gives the rules exactly as the paper writes them.
    ///
    /// Raises
    /// ------
    /// InvalidArgumentError
    ///     An empty `lz`, a negative constant, σ outside (0, 1), α ≤ 0 or w < 1.
    PyPaperTrigger,
    bounds::PaperTrigger,
    "PaperTrigger"
);
bound_trigger!(
    /// The measured-error variant of the rule (Eqtami et al.): solve when
    /// L_Z_j ‖x − x̂(k|s)‖ > σ α Σ ‖x_t − r*‖^w over the steps since the last solve.
    ///
    /// Where `PaperTrigger` bounds the future error with ε, this rule uses the error it measures
    /// at each step (rule "measured_error"), and needs no disturbance bound: `bound` is kept for
    /// reporting (and for the safety rule of `EventTriggeredMPC`). The horizon lapse and the
    /// first step force a solve as in `PaperTrigger`.
    ///
    /// Parameters
    /// ----------
    /// lz : sequence of float, length N
    ///     L_Z_0 … L_Z_(N−1) of (17), scaled by κ.
    /// lfhat : float
    ///     L_f̂ > 0.
    /// alpha : float
    ///     α > 0 of Assumption 2.
    /// w : float
    ///     w ≥ 1 of Assumption 2.
    /// sigma : float
    ///     σ ∈ (0, 1).
    /// bound : float
    ///     A disturbance bound ≥ 0: for the quiet region (rule "quiet", as in `PaperTrigger`)
    ///     and for reporting.
    /// quiet : bool, default True
    ///     Stay quiet within ρ of r*; False gives the rule as written.
    PyMeasuredErrorTrigger,
    bounds::MeasuredErrorTrigger,
    "MeasuredErrorTrigger"
);

/// Time-triggered MPC: solve every `every` steps (rule "periodic").
///
/// The classic MPC with `every=1`. It ignores the state and the error; it takes them so that it
/// can stand wherever a `PaperTrigger` does.
///
/// Parameters
/// ----------
/// every : int, default 1
///     Steps between solves, ≥ 1.
#[pyclass(module = "etmpc._core", name = "PeriodicTrigger")]
pub(crate) struct PyPeriodicTrigger {
    inner: bounds::PeriodicTrigger,
}

#[pymethods]
impl PyPeriodicTrigger {
    #[new]
    #[pyo3(signature = (every=None))]
    fn new(every: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let every = every.map(|e| count("every", e)).transpose()?.unwrap_or(1);
        Ok(Self { inner: bounds::PeriodicTrigger::new(every).map_err(bounds_err)? })
    }
    /// Forgets every solve: the state of a new run.
    fn reset(&mut self) {
        self.inner.reset();
    }
    /// Records a solve at this step.
    ///
    /// Parameters
    /// ----------
    /// x_err : sequence of float, optional
    ///     Ignored (accepted for the common interface of the triggers).
    #[pyo3(signature = (x_err=None))]
    fn solved(&mut self, x_err: Option<Vec<f64>>) {
        let _ = x_err;
        self.inner.solved();
    }
    /// Decides at this step: a solve every `every` steps.
    ///
    /// Parameters
    /// ----------
    /// x_err : sequence of float, optional
    ///     Ignored.
    /// e : float, optional
    ///     Ignored.
    ///
    /// Returns
    /// -------
    /// Decision
    ///     Rule "initial" before the first solve, then "periodic".
    #[pyo3(signature = (x_err=None, e=None))]
    fn check(&mut self, x_err: Option<Vec<f64>>, e: Option<f64>) -> PyDecision {
        let _ = (x_err, e);
        PyDecision { inner: self.inner.check() }
    }
    /// Steps between solves.
    #[getter]
    fn every(&self) -> usize {
        self.inner.every()
    }
}

/// The safety rule's decision at one step (design note 10): the state outside the box
/// ("left_box"), a one-step error above the bound assumed, or the prediction error above the
/// threshold ("bound_exceeded"). `etmpc.safety.SafetyRule` builds it from the controller's
/// options and asks it at every step.
///
/// Parameters
/// ----------
/// x_min, x_max : sequence of float
///     The box the constants hold on (x_min <= x_max).
/// threshold : str
///     "margin", "measured", "radii" or "linear".
/// lfhat : float
///     L_f̂ > 0 ("margin", "radii"; any positive value for the others).
/// horizon : int
///     N ("radii" stops growing there).
/// amplification_fraction : float
///     ν^(1/w) >= 0: "margin" adds the measured check outside this fraction of r*'s distance to
///     the box.
///
/// Raises
/// ------
/// InvalidArgumentError
///     A box with x_min > x_max or NaN, an unknown threshold, L_f̂ <= 0.
#[pyclass(module = "etmpc._core", name = "SafetyRule", frozen)]
pub(crate) struct PySafetyRule {
    inner: bounds::SafetyRule,
}

#[pymethods]
impl PySafetyRule {
    #[new]
    fn new(x_min: Vec<f64>, x_max: Vec<f64>, threshold: &str, lfhat: f64, horizon: usize, amplification_fraction: f64) -> PyResult<Self> {
        let threshold = Threshold::parse(threshold).map_err(bounds_err)?;
        let inner = bounds::SafetyRule::new(x_min, x_max, threshold, lfhat, horizon, amplification_fraction).map_err(bounds_err)?;
        Ok(Self { inner })
    }
    /// A forced solve (a `Decision` with rule "left_box" or "bound_exceeded"), or None.
    ///
    /// Parameters
    /// ----------
    /// x, reference : sequence of float
    ///     The measured state and r*.
    /// e : float
    ///     The prediction error ‖x − x̂(t|s)‖.
    /// since : int
    ///     Steps since the last solve.
    /// next_predicted : sequence of float or None
    ///     x̂(t+1|s) of the plan in force; None before the first plan (only the box is checked).
    /// model_error, assumed_bound : float
    ///     The last one-step error of f̂ and the bound it was measured against.
    /// error_sum : float
    ///     The one-step errors since the solve, summed.
    /// bound : float
    ///     The trigger's bound in force (NaN for none).
    /// quiet : bool
    ///     The trigger decided "quiet": only the box is checked.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (x, reference, e, since, next_predicted, model_error, assumed_bound, error_sum, bound, quiet))]
    fn check(
        &self,
        x: Vec<f64>,
        reference: Vec<f64>,
        e: f64,
        since: usize,
        next_predicted: Option<Vec<f64>>,
        model_error: f64,
        assumed_bound: f64,
        error_sum: f64,
        bound: f64,
        quiet: bool,
    ) -> PyResult<Option<PyDecision>> {
        let step = SafetyStep {
            x: &x,
            reference: &reference,
            e,
            since,
            next_predicted: next_predicted.as_deref(),
            model_error,
            assumed_bound,
            error_sum,
            bound,
        };
        Ok(self.inner.check(&step, quiet).map_err(bounds_err)?.map(|inner| PyDecision { inner }))
    }
    /// The prediction error the rule allows at this step (arguments as for `check`; NaN where
    /// the threshold needs a bound the trigger does not have).
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (x, reference, since, next_predicted, error_sum, bound))]
    fn allowed_error(
        &self,
        x: Vec<f64>,
        reference: Vec<f64>,
        since: usize,
        next_predicted: Option<Vec<f64>>,
        error_sum: f64,
        bound: f64,
    ) -> PyResult<f64> {
        let step = SafetyStep {
            x: &x,
            reference: &reference,
            e: 0.0,
            since,
            next_predicted: next_predicted.as_deref(),
            model_error: 0.0,
            assumed_bound: 0.0,
            error_sum,
            bound,
        };
        self.inner.allowed_error(&step).map_err(bounds_err)
    }
    /// The distance from `reference` to the box's boundary (the triggers' ``quiet_limit``).
    fn distance_inside(&self, reference: Vec<f64>) -> f64 {
        self.inner.distance_inside(&reference)
    }
    /// The ball around r* inside which "margin" leaves out the measured check.
    fn amplification_radius(&self, reference: Vec<f64>) -> f64 {
        self.inner.amplification_radius(&reference)
    }
    /// The threshold's name.
    #[getter]
    fn threshold(&self) -> &'static str {
        self.inner.threshold().name()
    }
}
