//! Core LSSVR checks against independent computations (no Python involved).

use etmpc::lssvr::Rows;
use etmpc::{Kernel, Lssvr, LssvrError, LssvrParams, OnlineLssvr, OnlineParams};
use faer::prelude::*;
use faer::Mat;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn random(rng: &mut StdRng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-2.0..2.0)).collect()
}

fn rows<'a>(v: &'a [f64], n: usize, d: usize) -> Rows<'a> {
    Rows::new("X", v, n, d).unwrap()
}

/// Solves the full bordered KKT system [0 1ᵀ; 1 K + I/c] [b; α] = [0; y] with a partial-pivot LU.
fn bordered_solve(kernel: Kernel, x: &[f64], n: usize, d: usize, y: &[f64], m: usize, c: f64) -> (Vec<f64>, Vec<f64>) {
    let k = |i: usize, j: usize| {
        let sq: f64 = (0..d).map(|t| (x[i * d + t] - x[j * d + t]).powi(2)).sum();
        kernel.eval_sq(sq)
    };
    let a = Mat::<f64>::from_fn(n + 1, n + 1, |i, j| match (i, j) {
        (0, 0) => 0.0,
        (0, _) | (_, 0) => 1.0,
        _ => k(i - 1, j - 1) + if i == j { 1.0 / c } else { 0.0 },
    });
    let rhs = Mat::<f64>::from_fn(n + 1, m, |i, j| if i == 0 { 0.0 } else { y[(i - 1) * m + j] });
    let sol = a.partial_piv_lu().solve(&rhs);
    let bias = (0..m).map(|j| sol[(0, j)]).collect();
    let alpha = (0..n * m).map(|t| sol[(1 + t / m, t % m)]).collect();
    (alpha, bias)
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs())).max(1e-300);
    a.iter().zip(b).fold(0.0f64, |s, (x, y)| s.max((x - y).abs())) / scale
}

#[test]
fn fit_matches_dense_bordered_solve() {
    let mut rng = StdRng::seed_from_u64(1);
    for (n, d, m, kernel) in [(30, 2, 1, Kernel::Rbf { gamma: 0.7 }), (60, 5, 3, Kernel::Laplacian { gamma: 0.3 })] {
        let x = random(&mut rng, n * d);
        let y = random(&mut rng, n * m);
        let params = LssvrParams::new(kernel, 50.0, false).unwrap();
        let model = Lssvr::fit(params, rows(&x, n, d), Rows::new("Y", &y, n, m).unwrap()).unwrap();
        let (alpha, bias) = bordered_solve(kernel, &x, n, d, &y, m, 50.0);
        assert!(max_rel(model.alpha(), &alpha) < 1e-9, "alpha differs");
        assert!(max_rel(model.bias(), &bias) < 1e-9, "bias differs");
    }
}

#[test]
fn loo_matches_explicit_refits() {
    let mut rng = StdRng::seed_from_u64(2);
    let (n, d, m) = (25, 3, 2);
    let x = random(&mut rng, n * d);
    let y = random(&mut rng, n * m);
    let params = LssvrParams::new(Kernel::Rbf { gamma: 0.5 }, 20.0, false).unwrap();
    let model = Lssvr::fit(params, rows(&x, n, d), Rows::new("Y", &y, n, m).unwrap()).unwrap();
    let loo = model.loo_residuals().unwrap();
    for i in 0..n {
        let keep: Vec<usize> = (0..n).filter(|&t| t != i).collect();
        let xi: Vec<f64> = keep.iter().flat_map(|&t| x[t * d..(t + 1) * d].to_vec()).collect();
        let yi: Vec<f64> = keep.iter().flat_map(|&t| y[t * m..(t + 1) * m].to_vec()).collect();
        let refit = Lssvr::fit(params, rows(&xi, n - 1, d), Rows::new("Y", &yi, n - 1, m).unwrap()).unwrap();
        let pred = refit.predict_one(&x[i * d..(i + 1) * d]).unwrap();
        for j in 0..m {
            let explicit = y[i * m + j] - pred[j];
            assert!((loo[i * m + j] - explicit).abs() < 1e-8 * (1.0 + explicit.abs()), "sample {i} output {j}");
        }
    }
}

#[test]
fn sliding_window_equals_fresh_fit() {
    let mut rng = StdRng::seed_from_u64(3);
    let (w, d, m) = (40, 3, 2);
    let kernel = Kernel::Rbf { gamma: 0.8 };
    let mut online = OnlineLssvr::new(OnlineParams { kernel, c: 100.0, window: w, ..Default::default() }).unwrap();
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for _ in 0..1500 {
        let x = random(&mut rng, d);
        let y = random(&mut rng, m);
        online.update(&x, &y).unwrap();
        xs.push(x);
        ys.push(y);
    }
    let first = xs.len() - w;
    let xw: Vec<f64> = xs[first..].concat();
    let yw: Vec<f64> = ys[first..].concat();
    let fresh = Lssvr::fit(LssvrParams::new(kernel, 100.0, false).unwrap(), rows(&xw, w, d), Rows::new("Y", &yw, w, m).unwrap()).unwrap();
    assert_eq!(online.n_samples(), w);
    assert!(max_rel(online.alpha(), fresh.alpha()) < 1e-9);
    assert!(max_rel(online.bias(), fresh.bias()) < 1e-9);
    let probe = random(&mut rng, d);
    let a = online.expansion().unwrap().predict_one(&probe).unwrap();
    let b = fresh.predict_one(&probe).unwrap();
    assert!(max_rel(&a, &b) < 1e-9);
    let (la, lb) = (online.loo_residuals().unwrap(), fresh.loo_residuals().unwrap());
    assert!(max_rel(&la, &lb) < 1e-8);
}

#[test]
fn bad_input_is_an_error_and_changes_nothing() {
    let x = [0.0, 1.0, 2.0, 3.0];
    let y = [1.0, 2.0];
    let p = LssvrParams::default();
    assert!(matches!(Rows::new("X", &x, 3, 2), Err(LssvrError::InvalidArgument { arg: "X", .. })));
    let nan = [0.0, f64::NAN, 2.0, 3.0];
    assert!(matches!(
        Lssvr::fit(p, rows(&nan, 2, 2), Rows::new("Y", &y, 2, 1).unwrap()),
        Err(LssvrError::InvalidArgument { arg: "X", .. })
    ));
    assert!(matches!(
        Lssvr::fit(p, rows(&x, 2, 2), Rows::new("Y", &y[..1], 1, 1).unwrap()),
        Err(LssvrError::InvalidArgument { arg: "Y", .. })
    ));
    assert!(matches!(LssvrParams::new(Kernel::Rbf { gamma: 1.0 }, -1.0, true), Err(LssvrError::InvalidArgument { arg: "c", .. })));
    assert!(matches!(Kernel::new("rbf", 0.0), Err(LssvrError::InvalidArgument { arg: "gamma", .. })));
    assert!(matches!(Kernel::new("poly", 1.0), Err(LssvrError::InvalidArgument { arg: "kernel", .. })));
    let model = Lssvr::fit(p, rows(&x, 2, 2), Rows::new("Y", &y, 2, 1).unwrap()).unwrap();
    assert!(matches!(model.predict_one(&[1.0]), Err(LssvrError::InvalidArgument { arg: "x", .. })));
    assert!(matches!(Lssvr::from_json("{}"), Err(LssvrError::Format(_))));

    let mut online = OnlineLssvr::new(OnlineParams { window: 5, ..Default::default() }).unwrap();
    assert!(matches!(online.expansion(), Err(LssvrError::NotFitted)));
    online.update(&[1.0, 2.0], &[0.5]).unwrap();
    let before = online.alpha().to_vec();
    assert!(online.update(&[1.0], &[0.5]).is_err());
    assert!(online.update(&[1.0, f64::INFINITY], &[0.5]).is_err());
    assert_eq!(online.alpha(), &before[..]);
    assert_eq!(online.n_samples(), 1);
    assert!(matches!(
        OnlineLssvr::new(OnlineParams { window: 1, ..Default::default() }),
        Err(LssvrError::InvalidArgument { arg: "window", .. })
    ));
}

#[test]
fn json_round_trip_is_exact() {
    let mut rng = StdRng::seed_from_u64(4);
    let (n, d, m) = (20, 2, 2);
    let x = random(&mut rng, n * d);
    let y = random(&mut rng, n * m);
    let model = Lssvr::fit(LssvrParams::default(), rows(&x, n, d), Rows::new("Y", &y, n, m).unwrap()).unwrap();
    let back = Lssvr::from_json(&model.to_json()).unwrap();
    assert_eq!(back.alpha(), model.alpha());
    assert_eq!(back.bias(), model.bias());
    let probe = random(&mut rng, d);
    assert_eq!(back.predict_one(&probe).unwrap(), model.predict_one(&probe).unwrap());
}

#[test]
fn weighted_hessian_matches_finite_differences_of_the_jacobian() {
    let mut rng = StdRng::seed_from_u64(5);
    let (n, d, m) = (60, 4, 2);
    let x = random(&mut rng, n * d);
    let y = random(&mut rng, n * m);
    for (kernel, standardize) in [(Kernel::Rbf { gamma: 0.7 }, true), (Kernel::Laplacian { gamma: 0.4 }, false)] {
        let model = Lssvr::fit(LssvrParams::new(kernel, 50.0, standardize).unwrap(), rows(&x, n, d), rows(&y, n, m)).unwrap();
        let z = random(&mut rng, d);
        let w = [0.7, -1.3];
        let h = model.expansion().weighted_hessian(&z, &w).unwrap();
        let eps = 1e-6;
        for b in 0..d {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[b] += eps;
            zm[b] -= eps;
            let (jp, jm) = (model.jacobian(&zp).unwrap(), model.jacobian(&zm).unwrap());
            for a in 0..d {
                let fd: f64 = (0..m).map(|j| w[j] * (jp[j * d + a] - jm[j * d + a]) / (2.0 * eps)).sum();
                assert!((h[a * d + b] - fd).abs() <= 1e-5 * (1.0 + fd.abs()), "{kernel:?} ({a}, {b}): {} vs {fd}", h[a * d + b]);
            }
        }
        // a wrong weight vector is an error, not a panic
        assert!(model.expansion().weighted_hessian(&z, &[1.0]).is_err());
    }
}

#[test]
fn derivatives_far_from_the_data_are_zero_not_nan() {
    // Data of spread 0.01 standardised: at 1e308 the scaled point overflows to ∞, every kernel
    // value underflows to 0, and the terms are 0·∞, which the derivatives must count as 0.
    let mut rng = StdRng::seed_from_u64(8);
    let (n, d, m) = (30, 2, 2);
    let x: Vec<f64> = random(&mut rng, n * d).iter().map(|v| 0.01 * v).collect();
    let y = random(&mut rng, n * m);
    let model = Lssvr::fit(LssvrParams::new(Kernel::Rbf { gamma: 0.5 }, 50.0, true).unwrap(), rows(&x, n, d), rows(&y, n, m)).unwrap();
    let far = [1e308, -1e308];
    let e = model.expansion();
    // The case is the one meant: the scaled differences are infinite (a naive sum is NaN).
    assert!(((far[0] - e.scaling.shift[0]) / e.scaling.scale[0]).is_infinite());
    let (jac, hess) = e.derivatives(&far, Some(&[1.0, -2.0])).unwrap();
    assert!(jac.iter().chain(hess.as_ref().unwrap()).all(|v| *v == 0.0), "{jac:?} {hess:?}");
    // Near the data the derivatives are not all zero (the test can fail).
    let (near, _) = e.derivatives(&x[..d], None).unwrap();
    assert!(near.iter().any(|v| *v != 0.0));
}
