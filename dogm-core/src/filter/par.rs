//! Deterministic parallelism: fixed chunk sizes and per-chunk random streams.
//!
//! Every parallel pass of the filter splits its data into chunks of a *fixed* size (never
//! derived from the thread count), computes each chunk independently and combines chunk results
//! in chunk order. Random numbers come from one PCG stream per (cycle, stage, chunk), seeded from
//! a single per-cycle seed drawn from the caller's RNG. Together this makes the filter's output
//! bit-identical for any rayon thread count.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// Cells per chunk in per-cell passes.
pub(crate) const CELL_CHUNK: usize = 8192;
/// Particles per chunk in per-particle passes.
pub(crate) const PARTICLE_CHUNK: usize = 4096;

/// Stage tags of the random streams (distinct per use within a cycle).
pub(crate) mod stage {
    pub const PREDICT: u64 = 1;
    pub const BIRTH: u64 = 2;
    pub const RESAMPLE: u64 = 3;
}

/// The random stream of one chunk of one stage of one cycle.
#[inline]
pub(crate) fn stream(cycle_seed: u64, stage: u64, chunk: usize) -> Pcg64Mcg {
    // Odd multipliers keep (stage, chunk) pairs distinct; seed_from_u64 scrambles the result.
    let key = cycle_seed
        ^ stage.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (chunk as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    Pcg64Mcg::seed_from_u64(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_differ_by_stage_and_chunk_and_repeat() {
        let a: u64 = stream(7, stage::PREDICT, 0).random();
        let b: u64 = stream(7, stage::PREDICT, 1).random();
        let c: u64 = stream(7, stage::BIRTH, 0).random();
        let d: u64 = stream(7, stage::PREDICT, 0).random();
        assert_ne!(a, b);
        assert_ne!(a, c);
        assert_eq!(a, d);
    }
}
