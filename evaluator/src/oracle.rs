//! The oracle corrector: a "perfect network" that answers every cycle with the labeler's ground
//! truth, as one-hot probabilities (confidence 1).
//!
//! Run through the same Table I fusion and feedback loop as the learned network
//! (`evaluator --oracle`), it measures the *ceiling* of the hybrid on a dataset: what the
//! heuristic fusion (`d_min`, `c_min`, "unknown stays unknown", "occupancy is never removed") lets
//! through even when the network is never wrong. A gap between the learned hybrid and the oracle
//! is the network's; a gap between the oracle and the ground truth is the fusion's and the data's.
//!
//! At each cycle the boxes are the devkit's `get_boxes` at the cycle's reference sample_data
//! (interpolated between keyframes, [`boxes_at`]), labelled onto the current map (channel block
//! 0 of the stack, in the current ego view) with the same [`Labeler`] rules as the evaluation's
//! ground truth. Not for training: it reads the annotations.
//!
//! [`OracleCells`] splits the ceiling by the DOGM's state: the oracle may answer with the ground
//! truth only on the cells the DOGM calls, say, dynamic (what correcting its dynamic answers —
//! Table I's D → S flips — is worth), static (S → D) or free (F → S/D near a detection).
//! Elsewhere it answers "unknown" with confidence 1, which Table I's U column never acts on (the
//! cell keeps its DOGM state whatever view the answer is resampled from).

use dogm_core::corrector::Corrector;
use dogm_core::dataset::{NuScenes, boxes_at};
use dogm_core::error::CorrectorError;
use dogm_core::grid::{CellState, GridFrame, GridSpec, NUM_STATES, argmax_planes_into};
use dogm_core::input::CycleInput;
use labeler::Labeler;
use labeler::drive::annotation_box;

/// Which cells the oracle answers with the ground truth, by the DOGM's arg-max state there
/// (module doc). Default: every cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OracleCells {
    by_state: [bool; NUM_STATES],
}

impl Default for OracleCells {
    fn default() -> Self {
        OracleCells::ALL
    }
}

impl OracleCells {
    /// Every cell: the full ceiling of the hybrid.
    pub const ALL: OracleCells = OracleCells {
        by_state: [true; NUM_STATES],
    };

    /// Only the cells whose DOGM arg-max is one of `states`.
    pub fn only(states: &[CellState]) -> Self {
        let mut by_state = [false; NUM_STATES];
        for s in states {
            by_state[s.index()] = true;
        }
        OracleCells { by_state }
    }

    /// Whether a cell whose DOGM arg-max is `dogm_state` (a channel index) gets the ground truth.
    #[inline]
    pub fn answers(self, dogm_state: u8) -> bool {
        self.by_state
            .get(usize::from(dogm_state))
            .copied()
            .unwrap_or(false)
    }

    /// Whether every cell gets the ground truth.
    pub fn is_all(self) -> bool {
        self.by_state.iter().all(|&b| b)
    }

    /// "all cells", or e.g. "cells the DOGM calls free or static".
    pub fn name(self) -> String {
        if self.is_all() {
            return "all cells".to_owned();
        }
        let names: Vec<&str> = CellState::ALL
            .iter()
            .filter(|s| self.by_state[s.index()])
            .map(|s| s.name())
            .collect();
        match names.as_slice() {
            [] => "no cells".to_owned(),
            [one] => format!("cells the DOGM calls {one}"),
            [init @ .., last] => format!("cells the DOGM calls {} or {last}", init.join(", ")),
        }
    }
}

/// See the module doc.
pub struct OracleCorrector<'a> {
    db: &'a NuScenes,
    labeler: Labeler,
    cells: OracleCells,
    /// The cycle being corrected: its ego pose and reference sample_data token.
    cycle: Option<(dogm_core::grid::EgoPose2, String)>,
    states: Vec<u8>,
}

impl<'a> OracleCorrector<'a> {
    /// An oracle over `db`'s annotations with the ground truth's labelling rules.
    pub fn new(db: &'a NuScenes, labeler: Labeler) -> Self {
        OracleCorrector {
            db,
            labeler,
            cells: OracleCells::ALL,
            cycle: None,
            states: Vec::new(),
        }
    }

    /// The same oracle, answering only on `cells` (default [`OracleCells::ALL`]).
    pub fn with_cells(mut self, cells: OracleCells) -> Self {
        self.cells = cells;
        self
    }
}

impl Corrector for OracleCorrector<'_> {
    fn history_len(&self) -> usize {
        1
    }

    fn begin_cycle(&mut self, input: &CycleInput) {
        self.cycle = Some((input.ego, input.sample_data_token.clone()));
    }

    fn correct(
        &mut self,
        spec: &GridSpec,
        stack: &[f32],
        probs_out: &mut [f32],
    ) -> Result<(), CorrectorError> {
        let Some((pose, token)) = &self.cycle else {
            return Err(CorrectorError(
                "oracle: no cycle announced (begin_cycle was not called)".to_owned(),
            ));
        };
        let n = spec.cells();
        if stack.len() < NUM_STATES * n || probs_out.len() != NUM_STATES * n {
            return Err(CorrectorError(format!(
                "oracle: stack of {} / output of {} values for {n} cells",
                stack.len(),
                probs_out.len()
            )));
        }
        let annotations = boxes_at(self.db, token)
            .map_err(|e| CorrectorError(format!("oracle: boxes of sample_data {token}: {e}")))?;
        let frame = GridFrame::Ego { pose: *pose };
        argmax_planes_into(stack, n, &mut self.states);
        let gt = self
            .labeler
            .label_states_world(
                spec,
                &frame,
                &self.states,
                annotations.iter().map(|a| annotation_box(a).footprint),
            )
            .map_err(|e| CorrectorError(format!("oracle: labelling sample_data {token}: {e}")))?;
        probs_out.fill(0.0);
        for (c, (&l, &own)) in gt.labels.iter().zip(&self.states).enumerate() {
            let answer = if self.cells.answers(own) {
                l
            } else {
                CellState::Unknown as u8
            };
            probs_out[usize::from(answer) * n + c] = 1.0;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_selection_follows_the_dogm_state() {
        use CellState::*;
        for s in CellState::ALL {
            assert!(OracleCells::ALL.answers(s as u8));
        }
        let dynamic = OracleCells::only(&[Dynamic]);
        let others = OracleCells::only(&[Free, Static]);
        assert!(dynamic.answers(Dynamic as u8) && !dynamic.answers(Static as u8));
        assert!(others.answers(Free as u8) && others.answers(Static as u8));
        assert!(!others.answers(Dynamic as u8) && !others.answers(Unknown as u8));
        assert!(!others.answers(7), "a value outside 0..4 is never answered");
        assert!(OracleCells::ALL.is_all() && !others.is_all());
        assert_eq!(others.name(), "cells the DOGM calls free or static");
        assert_eq!(dynamic.name(), "cells the DOGM calls dynamic");
        assert_eq!(OracleCells::default(), OracleCells::ALL);
    }
}
