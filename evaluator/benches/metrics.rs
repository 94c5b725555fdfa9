//! Metric kernels at evaluation scale.
//! `cargo bench -p evaluator --bench metrics`
//! - Table II: one 500 × 500 keyframe into the confusion matrix;
//! - AP: devkit accumulate over 200 samples, 2 000 GT, 6 000 predictions, one threshold.

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use evaluator::ConfusionMatrix;
use evaluator::ap::{GtPoint, PredPoint, accumulate, calc_ap};

fn bench(c: &mut Criterion) {
    let n = 500 * 500;
    let gt: Vec<u8> = (0..n).map(|i| (i % 11 % 4) as u8).collect();
    let pred: Vec<u8> = (0..n).map(|i| (i % 13 % 4) as u8).collect();
    c.bench_function("confusion add 500x500", |b| {
        b.iter(|| {
            let mut m = ConfusionMatrix::new();
            m.add(black_box(&gt), black_box(&pred))
                .map(|_| m.observed_cells())
        })
    });

    // Deterministic pseudo-random points (LCG), 10 GT and 30 predictions per sample.
    let mut s: u64 = 12345;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let gts: Vec<GtPoint> = (0..2000)
        .map(|i| GtPoint {
            sample: i / 10,
            xy_m: [next() * 100.0 - 50.0, next() * 100.0 - 50.0],
        })
        .collect();
    let preds: Vec<PredPoint> = (0..6000)
        .map(|i| PredPoint {
            sample: i / 30,
            xy_m: [next() * 100.0 - 50.0, next() * 100.0 - 50.0],
            score: next(),
        })
        .collect();
    c.bench_function("accumulate+calc_ap 2000 GT / 6000 preds", |b| {
        b.iter(|| {
            calc_ap(
                &accumulate(black_box(&gts), black_box(&preds), 2.0),
                0.1,
                0.1,
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
