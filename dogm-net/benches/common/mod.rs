//! Shared set-up of the dogm-net benches: deterministic inputs and targets, the backends built
//! into this binary, and criterion settings sized for a 2-core machine.

#![allow(dead_code)]

use std::time::Duration;

use criterion::Criterion;
use dogm_net::{ArchConfig, Batch, DeviceChoice};

/// Backends compiled into this bench binary (`--features ndarray` adds ndarray).
pub fn devices() -> Vec<DeviceChoice> {
    [DeviceChoice::Flex, DeviceChoice::Ndarray]
        .into_iter()
        .filter(|d| d.is_compiled())
        .collect()
}

/// Few samples: one training step at 256²×4 takes about a second.
pub fn criterion() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(8))
}

/// A plausible DOGMap stack: per cell a one-hot-ish 4-vector whose state follows a fixed
/// pattern, so activations are not degenerate.
pub fn stacks(arch: &ArchConfig, b: usize, side: usize) -> Vec<f32> {
    let n = side * side;
    let c = arch.in_channels();
    let mut v = vec![0.0f32; b * c * n];
    for s in 0..b {
        for m in 0..arch.history_len {
            for cell in 0..n {
                let state = (cell * 7 + cell / side * 3 + s + m) % 11 % 4;
                for ch in 0..4 {
                    v[(s * c + 4 * m + ch) * n + cell] = if ch == state { 0.85 } else { 0.05 };
                }
            }
        }
    }
    v
}

/// Targets with every state present.
pub fn targets(b: usize, side: usize) -> Vec<u8> {
    (0..b * side * side)
        .map(|i| ((i * 5 + i / side) % 13 % 4) as u8)
        .collect()
}

/// A training batch.
pub fn batch(arch: &ArchConfig, b: usize, side: usize) -> Batch {
    match Batch::new(
        stacks(arch, b, side),
        targets(b, side),
        b,
        arch.in_channels(),
        side,
    ) {
        Ok(batch) => batch,
        Err(e) => panic!("bench batch: {e}"),
    }
}
