//! Radar `.pcd` decode throughput on real-size files (125 points, zero-padded to 9471 bytes
//! like genuine nuScenes sweeps). Reports MB/s (whole file) and points/s.
//!
//! Run: `cargo bench -p dogm-core --bench pcd`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dogm_core::dataset::pcd::{PointFilter, RadarPoint, decode, encode};

fn real_size_file() -> Vec<u8> {
    let points: Vec<RadarPoint> = (0..125)
        .map(|i| RadarPoint {
            x: 0.2 * i as f32,
            y: -10.0 + 0.2 * i as f32,
            dyn_prop: (i % 8) as i8,
            id: i as i16,
            rcs: 0.5 * (i % 20) as f32,
            vx_comp: 0.25,
            vy_comp: -0.25,
            ambig_state: 3,
            invalid_state: (i % 3) as i8,
            ..RadarPoint::default()
        })
        .collect();
    encode(&points, None)
}

fn bench_decode(c: &mut Criterion) {
    let bytes = real_size_file();
    let path = Path::new("bench.pcd");
    let mut g = c.benchmark_group("pcd_decode_bytes");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("decode_125_points_9471_bytes", |b| {
        b.iter(|| decode(black_box(&bytes), path))
    });
    g.finish();

    let mut g = c.benchmark_group("pcd_decode_points");
    g.throughput(Throughput::Elements(125));
    g.bench_function("decode_125_points", |b| {
        b.iter(|| decode(black_box(&bytes), path))
    });
    g.bench_function("decode_and_default_filter_125_points", |b| {
        b.iter(|| {
            decode(black_box(&bytes), path).map(|mut p| {
                PointFilter::Default.apply(&mut p);
                p
            })
        })
    });
    g.finish();
}

criterion_group!(benches, bench_decode);
criterion_main!(benches);
