//! Issue 5 acceptance 4: inference (B = 1) at 256² and 512², and a full training step
//! (forward, weighted CE, backward, Adam) at 256² for B = 1 and 4, K = 4, default architecture,
//! on every CPU backend compiled in (`flex`; `ndarray` with `--features ndarray`).
//!
//! Inference = forward + argmax + copy to host (what the corrector pays per cycle, minus the
//! softmax). Train step = `TrainState::step` (reads the loss value back, so it is synchronous).
//!
//! Run: `cargo bench -p dogm-net --bench net [--features ndarray] [-- FILTER]`.

mod common;

use burn::prelude::*;
use criterion::{BenchmarkId, criterion_group, criterion_main};
use dogm_net::model::stacks_to_tensor;
use dogm_net::{ArchConfig, ClassWeights, DogmUNet, TrainState};

fn inference(c: &mut criterion::Criterion) {
    let arch = ArchConfig::default();
    let mut g = c.benchmark_group("inference");
    for choice in common::devices() {
        let Ok(dev) = choice.device() else { continue };
        for side in [256usize, 512] {
            // Set-up inside the closure: criterion calls it only for ids the filter keeps.
            g.bench_with_input(
                BenchmarkId::new(choice.name(), side),
                &side,
                |bch, &side| {
                    dev.seed(1);
                    let model = match DogmUNet::new(&arch, &dev) {
                        Ok(m) => m.valid(),
                        Err(e) => panic!("model: {e}"),
                    };
                    let input = common::stacks(&arch, 1, side);
                    bch.iter(|| {
                        let x = match stacks_to_tensor(&input, 1, arch.in_channels(), side, &dev) {
                            Ok(x) => x,
                            Err(e) => panic!("input: {e}"),
                        };
                        let labels = model.forward(x).argmax(1);
                        labels.into_data()
                    })
                },
            );
        }
    }
    g.finish();
}

fn train_step(c: &mut criterion::Criterion) {
    let arch = ArchConfig::default();
    let side = 256;
    let mut g = c.benchmark_group("train_step");
    for choice in common::devices() {
        let Ok(dev) = choice.device() else { continue };
        for b in [1usize, 4] {
            g.bench_function(
                BenchmarkId::new(choice.name(), format!("{side}x{b}")),
                |bch| {
                    let batch = common::batch(&arch, b, side);
                    let mut st = match TrainState::new(&arch, ClassWeights::uniform(true), &dev, 1)
                    {
                        Ok(s) => s,
                        Err(e) => panic!("train state: {e}"),
                    };
                    bch.iter(|| match st.step(&batch, 1e-3) {
                        Ok(loss) => loss,
                        Err(e) => panic!("step: {e}"),
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = common::criterion();
    targets = inference, train_step
}
criterion_main!(benches);
