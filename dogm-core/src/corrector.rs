//! The seam between the conventional DOGM and any learned state correction.
//!
//! dogm-core knows nothing of burn: it defines this trait and runs an implementation if given one
//! (`dogm-net` provides `NetCorrector`). The engine keeps the history of its own maps, aligns the
//! last K of them into the *current* ego-rotated view ([`crate::filter::history`]), calls
//! [`Corrector::correct`] once per cycle after the Bayes update, resamples the returned
//! probabilities back onto the world-aligned filter grid and merges them with the heuristic
//! fusion of paper Table I ([`crate::filter::fusion`]).

use crate::error::CorrectorError;
use crate::grid::GridSpec;

/// A per-cycle state correction.
///
/// # Shapes
/// - `stack`: `4·K × side × side` f32, channel-major. Map `k` (0 = current cycle, 1 = previous,
///   …) occupies channels `4k..4k+4` in the order unknown, free, static, dynamic. Every map is
///   expressed in the current ego-rotated view ([`crate::grid::GridFrame::Ego`]); cells that lay
///   outside an older grid, and history slots before the first K cycles, hold the filter's prior.
/// - `probs_out`: `4 × side × side` f32, channel-major, per-cell class probabilities (softmax,
///   summing to 1) in the same ego view and channel order. The fusion uses its argmax as `s_N` and
///   the maximum as the confidence `c`.
pub trait Corrector: Send {
    /// K: how many maps (current + K−1 previous) the corrector reads.
    fn history_len(&self) -> usize;
    /// Called by [`crate::filter::Dogm::step`] once per cycle, right before [`Corrector::correct`],
    /// with the cycle's input (time, ego pose, sample_data token). The default ignores it; a
    /// corrector that needs to know *when* it is (e.g. an oracle that looks up the ground-truth
    /// boxes of the cycle) keeps what it needs here.
    fn begin_cycle(&mut self, _input: &crate::input::CycleInput) {}

    /// Predicts corrected class probabilities for the current cycle.
    fn correct(
        &mut self,
        spec: &GridSpec,
        stack: &[f32],
        probs_out: &mut [f32],
    ) -> Result<(), CorrectorError>;
}
