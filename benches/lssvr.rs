//! Learning throughput of the LSSVR core: fit, predict and sliding-window update at
//! l ∈ {100, 500, 2000}, d = 5 inputs, m = 3 outputs; the fixed-size LSSVR's fit at
//! l ∈ {10⁴, 10⁵} and its predict_one with M = 500 prototypes (beside the exact LSSVR's at
//! l = 500 in `predict_one/500`). l = 10⁶ is measured once by a script, not here.
//! `compensator_stages`: what a compensated SQP iteration asks of an l = 400 expansion over a
//! horizon of 20 stages (values; Jacobians with the multiplier-weighted Hessians).

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use etmpc::lssvr::Rows;
use etmpc::mpc::Compensator;
use etmpc::{FixedSizeLssvr, FixedSizeParams, Lssvr, LssvrParams, OnlineLssvr, OnlineParams};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::hint::black_box;

const D: usize = 5;
const M: usize = 3;
const SIZES: [usize; 3] = [100, 500, 2000];

fn data(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let x = (0..n * D).map(|_| rng.random_range(-2.0..2.0)).collect();
    let y = (0..n * M).map(|_| rng.random_range(-1.0..1.0)).collect();
    (x, y)
}

fn params() -> LssvrParams {
    LssvrParams { standardize: false, ..Default::default() }
}

fn fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit");
    for &n in &SIZES {
        let (x, y) = data(n, 1);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| Lssvr::fit(params(), Rows::new("X", &x, n, D).unwrap(), Rows::new("Y", &y, n, M).unwrap()).unwrap())
        });
    }
    g.finish();
}

fn predict(c: &mut Criterion) {
    let mut g = c.benchmark_group("predict_one");
    for &n in &SIZES {
        let (x, y) = data(n, 2);
        let model = Lssvr::fit(params(), Rows::new("X", &x, n, D).unwrap(), Rows::new("Y", &y, n, M).unwrap()).unwrap();
        let z = [0.1, -0.3, 0.5, 0.7, -1.1];
        g.throughput(Throughput::Elements(1));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| b.iter(|| model.predict_one(black_box(&z)).unwrap()));
    }
    g.finish();
    let mut g = c.benchmark_group("predict_batch_1000");
    for &n in &SIZES {
        let (x, y) = data(n, 3);
        let model = Lssvr::fit(params(), Rows::new("X", &x, n, D).unwrap(), Rows::new("Y", &y, n, M).unwrap()).unwrap();
        let (q, _) = data(1000, 4);
        g.throughput(Throughput::Elements(1000));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| model.predict(Rows::new("X", &q, 1000, D).unwrap()).unwrap())
        });
    }
    g.finish();
}

fn update(c: &mut Criterion) {
    let mut g = c.benchmark_group("window_update");
    for &w in &SIZES {
        let (x, y) = data(w + 10_000, 5);
        let mut model = OnlineLssvr::new(OnlineParams { window: w, ..Default::default() }).unwrap();
        for i in 0..w {
            model.update(&x[i * D..(i + 1) * D], &y[i * M..(i + 1) * M]).unwrap();
        }
        let mut i = w;
        g.throughput(Throughput::Elements(1));
        g.bench_with_input(BenchmarkId::from_parameter(w), &w, |b, _| {
            b.iter_batched(
                || {
                    i = if i + 1 >= w + 10_000 { w } else { i + 1 };
                    i
                },
                |i| model.update(&x[i * D..(i + 1) * D], &y[i * M..(i + 1) * M]).unwrap(),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

fn fixed_params() -> FixedSizeParams {
    FixedSizeParams { standardize: false, ..Default::default() }
}

fn fixed_size_fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("fixed_size_fit_m500");
    g.sample_size(10);
    for &n in &[10_000usize, 100_000] {
        let (x, y) = data(n, 6);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| {
                FixedSizeLssvr::fit(fixed_params(), Rows::new("X", &x, n, D).unwrap(), Rows::new("Y", &y, n, M).unwrap(), None).unwrap()
            })
        });
    }
    g.finish();
}

fn fixed_size_predict(c: &mut Criterion) {
    let n = 5_000;
    let (x, y) = data(n, 7);
    let model = FixedSizeLssvr::fit(fixed_params(), Rows::new("X", &x, n, D).unwrap(), Rows::new("Y", &y, n, M).unwrap(), None).unwrap();
    assert_eq!(model.n_prototypes(), 500);
    let z = [0.1, -0.3, 0.5, 0.7, -1.1];
    // the exact LSSVR with l = M beside it, so that the ratio comes from one run
    let exact =
        Lssvr::fit(params(), Rows::new("X", &x[..500 * D], 500, D).unwrap(), Rows::new("Y", &y[..500 * M], 500, M).unwrap()).unwrap();
    let mut g = c.benchmark_group("fixed_size_predict_one");
    g.throughput(Throughput::Elements(1));
    g.bench_function("m500", |b| b.iter(|| model.predict_one(black_box(&z)).unwrap()));
    g.bench_function("exact_l500", |b| b.iter(|| exact.predict_one(black_box(&z)).unwrap()));
    g.finish();
}

fn compensator_stages(c: &mut Criterion) {
    let (l, stages) = (400, 20);
    let (x, y) = data(l, 8);
    let model = Lssvr::fit(params(), Rows::new("X", &x, l, D).unwrap(), Rows::new("Y", &y, l, M).unwrap()).unwrap();
    let g = model.expansion();
    let (zs, ys) = data(stages, 9);
    let (mut out, mut jac, mut h) = (vec![0.0; stages * M], vec![0.0; stages * M * D], vec![0.0; stages * D * D]);
    let mut group = c.benchmark_group("compensator_stages_l400_n20");
    group.throughput(Throughput::Elements(stages as u64));
    group.bench_function("values", |b| b.iter(|| g.eval_stages(black_box(&zs), &mut out).unwrap()));
    group.bench_function("jacobians_and_hessians", |b| {
        b.iter(|| g.derivatives_stages(black_box(&zs), &mut jac, Some((&ys, &mut h))).unwrap())
    });
    group.finish();
}

criterion_group! {
    name = fixed_size;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = fixed_size_fit, fixed_size_predict
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = fit, predict, update, compensator_stages
}
criterion_main!(benches, fixed_size);
