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

use dogm_core::corrector::Corrector;
use dogm_core::dataset::{NuScenes, boxes_at};
use dogm_core::error::CorrectorError;
use dogm_core::grid::{GridFrame, GridSpec, NUM_STATES, argmax_planes_into};
use dogm_core::input::CycleInput;
use labeler::Labeler;
use labeler::drive::annotation_box;

/// See the module doc.
pub struct OracleCorrector<'a> {
    db: &'a NuScenes,
    labeler: Labeler,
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
            cycle: None,
            states: Vec::new(),
        }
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
        for (c, &l) in gt.labels.iter().enumerate() {
            probs_out[usize::from(l) * n + c] = 1.0;
        }
        Ok(())
    }
}
