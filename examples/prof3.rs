use faer::{Mat, Par};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use std::time::Instant;
fn main() {
    let n = 2000;
    for par in [Par::rayon(0), Par::Seq, Par::rayon(0)] {
    for _ in 0..3 {
        let mut a = Mat::<f64>::from_fn(n, n, |i, j| (-(((i as f64) - (j as f64)) / 300.0).powi(2)).exp() + if i == j { 1e-3 } else { 0.0 });
        let params = Default::default();
        let mut mem = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(n, par, params));
        let t = Instant::now();
        llt::factor::cholesky_in_place(a.as_mut(), Default::default(), par, MemStack::new(&mut mem), params).unwrap();
        println!("{:?} chol {:?}", par, t.elapsed());
    }}
}
