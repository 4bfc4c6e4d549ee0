use etmpc::lssvr::Rows;
use etmpc::{Lssvr, LssvrParams};
use std::time::Instant;
fn main() {
    let n = 2000;
    let x: Vec<f64> = (0..n * 5).map(|i| ((i * 7919) % 1000) as f64 / 300.0).collect();
    let y: Vec<f64> = (0..n * 3).map(|i| (i as f64).sin()).collect();
    let m = Lssvr::fit(LssvrParams::default(), Rows::new("X", &x, n, 5).unwrap(), Rows::new("Y", &y, n, 3).unwrap()).unwrap();
    let z = [0.1, 0.2, 0.3, 0.4, 0.5];
    let t = Instant::now();
    let mut s = 0.0;
    for _ in 0..10000 { s += m.predict_one(&z).unwrap()[0]; }
    println!("predict_one {:?} {s}", t.elapsed() / 10000);
}
