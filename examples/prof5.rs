use etmpc::{OnlineLssvr, OnlineParams};
use std::time::Instant;
fn main() {
    let w: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(500);
    let d = 5; let m = 3;
    let n = w + 3000;
    let x: Vec<f64> = (0..n * d).map(|i| (((i * 7919) % 1000) as f64 / 300.0).sin()).collect();
    let y: Vec<f64> = (0..n * m).map(|i| (i as f64).sin()).collect();
    let mut o = OnlineLssvr::new(OnlineParams { window: w, ..Default::default() }).unwrap();
    for i in 0..w { o.update(&x[i*d..(i+1)*d], &y[i*m..(i+1)*m]).unwrap(); }
    let t = Instant::now();
    for i in w..n { o.update(&x[i*d..(i+1)*d], &y[i*m..(i+1)*m]).unwrap(); }
    println!("W={w} update {:?} refactors {}", t.elapsed() / 3000, o.n_refactors());
}
