//! Grid metrics of paper Table II: IoU, recall and precision per state (free, static, dynamic)
//! and their means, of predicted hard labels against ground-truth hard labels.
//!
//! **Observed cells** are the cells whose *ground truth* is not unknown. Only they are counted:
//! the GT (labeler output) keeps the DOGMap's unknown cells unknown, so unknown GT carries no
//! information. A prediction of unknown on an observed cell counts as a miss of the GT state.
//!
//! For a state `s` over observed cells: `TP = #(gt = s ∧ pred = s)`, `FP = #(gt ≠ s ∧ pred = s)`,
//! `FN = #(gt = s ∧ pred ≠ s)`; `IoU = TP/(TP+FP+FN)`, `recall = TP/(TP+FN)`,
//! `precision = TP/(TP+FP)`. A ratio with a zero denominator is undefined (`None`, JSON `null`);
//! the means are taken over the defined states. Counts are accumulated in a confusion matrix over
//! any number of keyframes, so the metrics are pooled over cells (not averaged per frame).

use dogm_core::grid::{CellState, NUM_STATES};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// The states Table II reports, in its column order.
pub const TABLE_STATES: [CellState; 3] = [CellState::Free, CellState::Static, CellState::Dynamic];

/// Cell counts `counts[gt][pred]` over observed cells (rows for unknown GT stay zero).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    /// `counts[gt state][predicted state]`, channel order of [`CellState`].
    pub counts: [[u64; NUM_STATES]; NUM_STATES],
    /// Grids added.
    pub frames: u64,
}

/// One metric per Table II state plus their mean.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateScores {
    /// Free space.
    pub free: Option<f64>,
    /// Static occupancy.
    pub static_: Option<f64>,
    /// Dynamic occupancy.
    pub dynamic: Option<f64>,
    /// Mean over the defined ones of the three.
    pub mean: Option<f64>,
}

impl StateScores {
    fn from_fn(f: impl Fn(CellState) -> Option<f64>) -> Self {
        let v = TABLE_STATES.map(&f);
        let defined: Vec<f64> = v.iter().flatten().copied().collect();
        StateScores {
            free: v[0],
            static_: v[1],
            dynamic: v[2],
            mean: (!defined.is_empty()).then(|| defined.iter().sum::<f64>() / defined.len() as f64),
        }
    }

    /// The values in Table II column order: free, static, dynamic, mean.
    pub fn columns(&self) -> [Option<f64>; 4] {
        [self.free, self.static_, self.dynamic, self.mean]
    }
}

/// Table II for one method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridMetrics {
    /// IoU per state and mIoU.
    pub iou: StateScores,
    /// Recall per state and mean recall.
    pub recall: StateScores,
    /// Precision per state and mean precision.
    pub precision: StateScores,
    /// Observed cells counted.
    pub observed_cells: u64,
}

fn ratio(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

impl ConfusionMatrix {
    /// An empty matrix.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one grid: `gt` and `pred` hard labels (`0..4`), same length and cell order.
    pub fn add(&mut self, gt: &[u8], pred: &[u8]) -> Result<(), EvalError> {
        if gt.len() != pred.len() {
            return Err(EvalError::GridSize {
                gt: gt.len(),
                pred: pred.len(),
            });
        }
        let mut counts = [[0u64; NUM_STATES]; NUM_STATES];
        for (c, (&g, &p)) in gt.iter().zip(pred).enumerate() {
            let (gi, pi) = (usize::from(g), usize::from(p));
            if gi >= NUM_STATES || pi >= NUM_STATES {
                return Err(EvalError::BadLabel {
                    cell: c,
                    value: if gi >= NUM_STATES { g } else { p },
                });
            }
            if gi != CellState::Unknown.index() {
                counts[gi][pi] += 1;
            }
        }
        for (row, add) in self.counts.iter_mut().zip(counts) {
            for (v, a) in row.iter_mut().zip(add) {
                *v += a;
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// Adds another matrix (e.g. from a parallel worker).
    pub fn merge(&mut self, other: &ConfusionMatrix) {
        for (row, add) in self.counts.iter_mut().zip(other.counts) {
            for (v, a) in row.iter_mut().zip(add) {
                *v += a;
            }
        }
        self.frames += other.frames;
    }

    /// `(TP, FP, FN)` of a state over observed cells.
    pub fn tp_fp_fn(&self, s: CellState) -> (u64, u64, u64) {
        let i = s.index();
        let tp = self.counts[i][i];
        let pred_s: u64 = self.counts.iter().map(|row| row[i]).sum();
        let gt_s: u64 = self.counts[i].iter().sum();
        (tp, pred_s - tp, gt_s - tp)
    }

    /// Observed cells counted.
    pub fn observed_cells(&self) -> u64 {
        self.counts.iter().flatten().sum()
    }

    /// IoU of a state.
    pub fn iou(&self, s: CellState) -> Option<f64> {
        let (tp, fp, fn_) = self.tp_fp_fn(s);
        ratio(tp, tp + fp + fn_)
    }

    /// Recall of a state.
    pub fn recall(&self, s: CellState) -> Option<f64> {
        let (tp, _, fn_) = self.tp_fp_fn(s);
        ratio(tp, tp + fn_)
    }

    /// Precision of a state.
    pub fn precision(&self, s: CellState) -> Option<f64> {
        let (tp, fp, _) = self.tp_fp_fn(s);
        ratio(tp, tp + fp)
    }

    /// The Table II numbers.
    pub fn metrics(&self) -> GridMetrics {
        GridMetrics {
            iou: StateScores::from_fn(|s| self.iou(s)),
            recall: StateScores::from_fn(|s| self.recall(s)),
            precision: StateScores::from_fn(|s| self.precision(s)),
            observed_cells: self.observed_cells(),
        }
    }
}
