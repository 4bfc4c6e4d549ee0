use etmpc::lssvr::Rows;
use etmpc::{Lssvr, LssvrParams};
use std::time::Instant;
fn main() {
    let n = 2000;
    let x: Vec<f64> = (0..n * 5).map(|i| ((i * 7919) % 1000) as f64 / 300.0).collect();
    let y: Vec<f64> = (0..n * 3).map(|i| (i as f64).sin()).collect();
    for _ in 0..5 {
        let t = Instant::now();
        let m = Lssvr::fit(LssvrParams::default(), Rows::new("X", &x, n, 5).unwrap(), Rows::new("Y", &y, n, 3).unwrap()).unwrap();
        println!("fit {:?} {}", t.elapsed(), m.bias()[0]);
    }
}
