//! Labelling one keyframe on the paper's grid (500 × 500 cells) with 60 boxes.
//! `cargo bench -p labeler --bench label`

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use dogm_core::grid::{EgoPose2, GridFrame, GridSpec};
use labeler::{LabelBox, Labeler, LabelerConfig};

fn boxes() -> Vec<LabelBox> {
    // Deterministic spread of cars and pedestrians over the grid.
    (0..60)
        .map(|i| {
            let t = f64::from(i);
            let car = i % 3 != 0;
            LabelBox {
                center_m: [((t * 7.3) % 90.0) - 45.0, ((t * 13.1) % 90.0) - 45.0],
                yaw_rad: t * 0.37,
                length_m: if car { 4.6 } else { 0.8 },
                width_m: if car { 1.9 } else { 0.7 },
                speed_mps: (i % 5) as f32 * 0.4,
                category: if car {
                    "vehicle.car"
                } else {
                    "human.pedestrian.adult"
                }
                .to_owned(),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let spec = GridSpec::default();
    let frame = GridFrame::Ego {
        pose: EgoPose2::default(),
    };
    let states: Vec<u8> = (0..spec.cells()).map(|c| (c % 7 % 4) as u8).collect();
    let b = boxes();
    let labeler = Labeler::new(LabelerConfig::default()).expect("default config validates");
    c.bench_function("label_states 500x500, 60 boxes", |bch| {
        bch.iter(|| {
            labeler
                .label_states(&spec, &frame, black_box(&states), black_box(&b))
                .map(|g| g.stats.cells_changed)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
