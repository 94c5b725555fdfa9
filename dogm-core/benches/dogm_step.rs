//! `dogm_step`: one DOGM cycle on the paper grid (500 × 500 cells at 0.2 m), 5 radars × 125
//! detections per cycle, up to 2·10⁵ particles, on 1 and 2 rayon threads.
//!
//! Besides the criterion measurements (`step/threads_1`, `step/threads_2`, `objects`), the
//! bench prints, before criterion starts:
//! - the per-stage medians (shift bookkeeping, particle predict, ISM, plane shift + Bayes update
//!   (the planes are shifted inside the update pass), particle update, total) over 100
//!   warmed-up cycles for each thread count;
//! - the number of heap allocations (and bytes) during 50 warmed-up steps, counted by a
//!   `stats_alloc` global allocator — the step is meant to allocate nothing;
//! - with one thread, the median CPU time of the step (worker thread, `/proc/thread-self/
//!   schedstat`), which does not grow when other processes load the machine;
//! - the clustering stage (`Dogm::objects`, HDBSCAN; a separate call that allocates) with its
//!   time and allocation count.
//!
//! Run: `cargo bench -p dogm-core --bench dogm_step`.

use std::alloc::System;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use dogm_core::filter::{Dogm, DogmConfig, StageTimings};
use dogm_core::grid::{EgoPose2, GridSpec};
use dogm_core::input::{CycleInput, Detection, RadarView};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

const CYCLE_US: i64 = 76_923;
const DETECTIONS_PER_RADAR: usize = 125;
/// nuScenes-like mountings (ego frame): (x, y, yaw).
const MOUNTS: [(f64, f64, f64); 5] = [
    (3.41, 0.0, 0.0),
    (2.42, 0.8, 1.54),
    (2.42, -0.8, -1.59),
    (-0.56, 0.63, 3.05),
    (-0.56, -0.62, -3.06),
];

struct Mover {
    p: [f64; 2],
    v: [f64; 2],
}

/// A deterministic urban-like scene: ego at 10 m/s on a gentle curve, 30 movers around it,
/// each radar returning 125 detections (movers first, then static structure and clutter).
fn scene(n_cycles: usize, seed: u64) -> Vec<CycleInput> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let dt = CYCLE_US as f64 * 1e-6;
    let mut movers: Vec<Mover> = (0..30)
        .map(|_| {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r: f64 = rng.random_range(8.0..40.0);
            let heading: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let speed: f64 = rng.random_range(1.0..14.0);
            Mover {
                p: [r * a.cos(), r * a.sin()],
                v: [speed * heading.cos(), speed * heading.sin()],
            }
        })
        .collect();
    let mut out = Vec::with_capacity(n_cycles);
    let mut ego = EgoPose2 {
        x_m: 1000.0,
        y_m: 600.0,
        yaw_rad: 0.2,
    };
    for k in 0..n_cycles {
        let t = k as i64 * CYCLE_US;
        ego.x_m += 10.0 * ego.yaw_rad.cos() * dt;
        ego.y_m += 10.0 * ego.yaw_rad.sin() * dt;
        ego.yaw_rad += 0.02 * dt;
        for m in &mut movers {
            m.p[0] += m.v[0] * dt;
            m.p[1] += m.v[1] * dt;
            // Keep movers near the ego (they live in ego-relative space, drifting).
            if m.p[0].hypot(m.p[1]) > 45.0 {
                m.p = [-0.5 * m.p[0], -0.5 * m.p[1]];
            }
        }
        let mut radars = Vec::with_capacity(5);
        let mut dets = Vec::with_capacity(5 * DETECTIONS_PER_RADAR);
        for (i, (mx, my, myaw)) in MOUNTS.iter().enumerate() {
            let view = RadarView {
                radar: i as u8,
                sensor_world_m: ego.world_from_ego(*mx, *my),
                yaw_world_rad: ego.yaw_rad + myaw,
                timestamp_us: t,
            };
            let s = view.sensor_world_m;
            let (sb, cb) = view.yaw_world_rad.sin_cos();
            let mut n = 0;
            let push = |p: [f64; 2], v: [f64; 2], dets: &mut Vec<Detection>| {
                let (dx, dy) = (p[0] - s[0], p[1] - s[1]);
                let r = dx.hypot(dy).max(1e-3);
                dets.push(Detection {
                    pos_world_m: p,
                    view: i as u16,
                    range_rate_mps: ((v[0] * dx + v[1] * dy) / r) as f32,
                    rcs_dbsm: 5.0,
                    doppler_valid: true,
                });
            };
            // Movers in this radar's ±50° sector: up to 4 points each.
            for m in &movers {
                let w = ego.world_from_ego(m.p[0], m.p[1]);
                let (dx, dy) = (w[0] - s[0], w[1] - s[1]);
                let xs = cb * dx + sb * dy;
                let ys = -sb * dx + cb * dy;
                if xs > 1.0 && ys.abs() < xs * 1.19 {
                    for j in 0..4 {
                        if n >= DETECTIONS_PER_RADAR / 2 {
                            break;
                        }
                        let off = 0.5 * (j as f64 - 1.5);
                        push([w[0] + off * -sb, w[1] + off * cb], m.v, &mut dets);
                        n += 1;
                    }
                }
            }
            // Static structure and clutter in the FOV.
            while n < DETECTIONS_PER_RADAR {
                let r: f64 = rng.random_range(3.0..50.0);
                let b: f64 = rng.random_range(-0.9..0.9);
                let (bs, bc) = (view.yaw_world_rad + b).sin_cos();
                push([s[0] + r * bc, s[1] + r * bs], [0.0, 0.0], &mut dets);
                n += 1;
            }
            radars.push(view);
        }
        out.push(CycleInput {
            timestamp_us: t,
            ego,
            radars,
            detections: dets,
            ..Default::default()
        });
    }
    out
}

fn new_engine() -> Dogm {
    let spec = GridSpec::new(100.0, 0.2).expect("paper grid");
    let cfg = DogmConfig::default();
    Dogm::new(spec, cfg.validate().expect("default config")).expect("engine")
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// CPU time (ns) the calling thread has run so far, from `/proc/thread-self/schedstat` (first
/// field); `None` where that file does not exist. Reads into a stack buffer (no allocation).
fn thread_cpu_ns() -> Option<u64> {
    use std::io::Read;
    let mut f = std::fs::File::open("/proc/thread-self/schedstat").ok()?;
    let mut buf = [0u8; 96];
    let n = f.read(&mut buf).ok()?;
    let s = std::str::from_utf8(&buf[..n]).ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn breakdown(threads: usize, inputs: &[CycleInput]) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let mut dogm = new_engine();
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let warm = 40;
        for c in &inputs[..warm] {
            dogm.step(c, &mut rng, None).expect("step");
        }
        let mut t: Vec<StageTimings> = Vec::new();
        let mut particles = Vec::new();
        let mut cpu_ms = Vec::new();
        for c in &inputs[warm..warm + 100] {
            let c0 = thread_cpu_ns();
            dogm.step(c, &mut rng, None).expect("step");
            if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
                cpu_ms.push((b - a) as f64 * 1e-6);
            }
            t.push(dogm.timings());
            particles.push(dogm.particles().len() as f64);
        }
        let col = |f: fn(&StageTimings) -> f64| median(&mut t.iter().map(f).collect::<Vec<_>>()) * 1e3;
        println!(
            "dogm_step stages, {threads} thread(s), median of 100 cycles (ms): shift bookkeeping {:.2} | \
             particle predict+sort {:.2} | ISM {:.2} | plane shift+update {:.2} | particle update+birth+resample {:.2} | \
             total {:.2}; particles median {:.0}",
            col(|s| s.shift_s),
            col(|s| s.particle_predict_s),
            col(|s| s.ism_s),
            col(|s| s.update_s),
            col(|s| s.particle_update_s),
            col(|s| s.total_s),
            median(&mut particles),
        );
        if threads == 1 && !cpu_ms.is_empty() {
            // With one rayon thread the whole step runs on this (worker) thread, so its CPU
            // time is the step's cost without the waiting caused by other processes.
            println!(
                "  step CPU time of the worker thread (load-independent), median {:.2} ms",
                median(&mut cpu_ms)
            );
        }
        let s = dogm.particle_stats();
        println!(
            "  last cycle: {} persistent, {} born, {} after resampling, dynamic mass {:.0}",
            s.persistent, s.born, s.resampled, s.dynamic_mass
        );
        // Allocation check: 50 more steps after warm-up.
        let region = Region::new(GLOBAL);
        for c in &inputs[warm + 100..warm + 150] {
            dogm.step(c, &mut rng, None).expect("step");
        }
        let st = region.change();
        println!(
            "  allocations during 50 warmed-up steps: {} allocs, {} reallocs, {} bytes",
            st.allocations, st.reallocations, st.bytes_allocated
        );
        // Clustering is a separate call (not part of `step`): the hdbscan crate allocates.
        let region = Region::new(GLOBAL);
        let t0 = Instant::now();
        let objs = dogm.objects().expect("objects");
        let dt = t0.elapsed().as_secs_f64() * 1e3;
        let st = region.change();
        println!(
            "  clustering (objects(), HDBSCAN over ≤ 4000 sampled particles): {dt:.1} ms, {} \
             objects, {} allocs / {} bytes (inside objects(), not step)",
            objs.len(),
            st.allocations,
            st.bytes_allocated
        );
    });
}

fn bench(c: &mut Criterion) {
    let inputs = scene(1600, 42);
    for threads in [1, 2] {
        breakdown(threads, &inputs);
    }
    let mut g = c.benchmark_group("dogm_step");
    g.sample_size(20).measurement_time(Duration::from_secs(12));
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        let mut dogm = new_engine();
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let warm = 40;
        let mut next = 0usize;
        g.bench_function(format!("step/threads_{threads}"), |b| {
            b.iter_custom(|iters| {
                pool.install(|| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        if next == 0 || next >= inputs.len() {
                            dogm.reset();
                            for c in &inputs[..warm] {
                                dogm.step(c, &mut rng, None).expect("step");
                            }
                            next = warm;
                        }
                        let t0 = Instant::now();
                        dogm.step(&inputs[next], &mut rng, None).expect("step");
                        total += t0.elapsed();
                        next += 1;
                    }
                    total
                })
            });
        });
        if threads == 1 {
            g.bench_function("objects", |b| b.iter(|| dogm.objects().expect("objects")));
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
