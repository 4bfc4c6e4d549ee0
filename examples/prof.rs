use faer::linalg::cholesky::llt::update::rank_r_update_clobber;
use faer::linalg::triangular_solve::*;
use faer::{Col, Mat, Par};
use std::time::Instant;
fn main() {
    let n = 2000;
    let a = Mat::<f64>::from_fn(n, n, |i, j| (-(((i as f64) - (j as f64)) / 300.0).powi(2)).exp() + if i == j { 1e-3 } else { 0.0 });
    let mut l = a.clone();
    let t = Instant::now();
    let llt = a.llt(faer::Side::Lower).unwrap();
    println!("llt {:?}", t.elapsed());
    l.copy_from(llt.L());
    let reps = 20;
    let t = Instant::now();
    for _ in 0..reps {
        let mut w = Mat::<f64>::from_fn(n, 1, |i, _| 1e-3 * (i as f64).sin());
        let mut one = Col::<f64>::from_fn(1, |_| 1.0);
        rank_r_update_clobber(l.as_mut(), w.as_mut(), one.as_diagonal_mut()).unwrap();
    }
    println!("rank1 {:?}", t.elapsed() / reps);
    for k in [4, 5] {
        let t = Instant::now();
        for _ in 0..reps {
            let mut r = Mat::<f64>::from_fn(n, k, |i, j| ((i + j) as f64).cos());
            solve_lower_triangular_in_place(l.as_ref(), r.as_mut(), Par::rayon(0));
            solve_upper_triangular_in_place(l.transpose(), r.as_mut(), Par::rayon(0));
        }
        println!("PAR fwd+bwd k={k} {:?}", t.elapsed() / reps);
    }
    for k in [1, 4, 5] {
        let t = Instant::now();
        for _ in 0..reps {
            let mut r = Mat::<f64>::from_fn(n, k, |i, j| ((i + j) as f64).cos());
            solve_lower_triangular_in_place(l.as_ref(), r.as_mut(), Par::Seq);
            solve_upper_triangular_in_place(l.transpose(), r.as_mut(), Par::Seq);
        }
        println!("fwd+bwd k={k} {:?}", t.elapsed() / reps);
    }
    let t = Instant::now();
    for _ in 0..reps {
        let mut r = Mat::<f64>::from_fn(n, 1, |i, j| ((i + j) as f64).cos());
        solve_lower_triangular_in_place(l.as_ref(), r.as_mut(), Par::Seq);
    }
    println!("fwd k=1 {:?}", t.elapsed() / reps);
    let t = Instant::now();
    let mut s = 0.0;
    for _ in 0..reps { for i in 0..n { s += (-(i as f64) * 1e-3).exp(); } }
    println!("exp n {:?} {s}", t.elapsed() / reps);
}
