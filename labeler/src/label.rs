//! The labelling rules of paper §III-B.2: correct a DOGMap's hard labels with boxes.
//!
//! For every box whose category is labelled ([`LabelerConfig::categories`]):
//! 1. its class is static if `speed < dynamic_speed_mps`, dynamic otherwise; a NaN speed follows
//!    [`LabelerConfig::nan_velocity`];
//! 2. every cell whose centre lies inside the footprint ([`crate::boxes::cells_in_box`]) and whose
//!    DOGMap state is **observed** (not unknown) takes that class — occupied cells change their
//!    static/dynamic class, free cells become occupied with it;
//! 3. unknown cells stay unknown, inside boxes or not.
//!
//! Cells covered by a static and a dynamic box become dynamic (the result does not depend on box
//! order). Cells outside every labelled box keep their state, except dynamic cells when
//! [`LabelerConfig::dynamic_outside_boxes`] is `static`; cells under a labelled box that
//! `nan_velocity = "ignore"` skips keep their state in any case (the box changes no cell).

use dogm_core::grid::{CellState, DogMap, GridFrame, GridSpec, NUM_STATES};
use serde::{Deserialize, Serialize};

use crate::boxes::{LabelBox, cells_in_box};
use crate::config::{LabelerConfig, NanVelocity, OutsideDynamic};
use crate::error::LabelError;

/// Paint value of cells covered only by boxes that `nan_velocity = "ignore"` skips (the free
/// index: boxes paint static or dynamic only, so it cannot clash with a class).
const KEEP: u8 = CellState::Free as u8;

/// Counts of what one labelling call did (written beside every GT file).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelStats {
    /// Boxes given.
    pub boxes_total: usize,
    /// Boxes of a labelled category that were applied.
    pub boxes_applied: usize,
    /// Applied boxes labelled static.
    pub boxes_static: usize,
    /// Applied boxes labelled dynamic.
    pub boxes_dynamic: usize,
    /// Labelled-category boxes with NaN speed (applied or ignored per the NaN policy).
    pub boxes_nan_speed: usize,
    /// Cells whose state differs from the input.
    pub cells_changed: usize,
    /// Cells inside an applied box that stayed unknown because they were not observed.
    pub cells_unknown_in_boxes: usize,
}

/// Ground-truth hard labels (`0..4`, [`CellState`] channel order) with what produced them.
#[derive(Debug, Clone, PartialEq)]
pub struct GtLabels {
    /// One label per cell, same indexing as the input grid.
    pub labels: Vec<u8>,
    /// Counts.
    pub stats: LabelStats,
}

/// Applies the labelling rules with a validated config.
#[derive(Debug, Clone)]
pub struct Labeler {
    cfg: LabelerConfig,
}

impl Labeler {
    /// A labeler; fails if the config does not validate.
    pub fn new(cfg: LabelerConfig) -> Result<Self, LabelError> {
        cfg.validate()?;
        Ok(Labeler { cfg })
    }

    /// The config in use.
    pub fn config(&self) -> &LabelerConfig {
        &self.cfg
    }

    /// The class a box paints: `None` if its category is not labelled, or its speed is NaN under
    /// the `ignore` policy; else `Static` or `Dynamic` by the speed threshold.
    pub fn box_state(&self, b: &LabelBox) -> Option<CellState> {
        if !self.cfg.labels_category(&b.category) {
            return None;
        }
        if b.speed_mps.is_nan() {
            return match self.cfg.nan_velocity {
                NanVelocity::Static => Some(CellState::Static),
                NanVelocity::Dynamic => Some(CellState::Dynamic),
                NanVelocity::Ignore => None,
            };
        }
        if b.speed_mps < self.cfg.dynamic_speed_mps {
            Some(CellState::Static)
        } else {
            Some(CellState::Dynamic)
        }
    }

    /// Labels hard states (`states[c]` in `0..4`, laid out by `spec`) with boxes given in the
    /// grid's frame (see [`LabelBox::world_to_grid_frame`]).
    pub fn label_states(
        &self,
        spec: &GridSpec,
        frame: &GridFrame,
        states: &[u8],
        boxes: &[LabelBox],
    ) -> Result<GtLabels, LabelError> {
        self.label_states_iter(spec, frame, states, boxes)
    }

    /// [`Self::label_states`] over any sequence of boxes (in the grid's frame), so that
    /// [`Self::label_states_world`] converts each box as it is painted instead of collecting
    /// the converted boxes first.
    fn label_states_iter<B: std::borrow::Borrow<LabelBox>>(
        &self,
        spec: &GridSpec,
        frame: &GridFrame,
        states: &[u8],
        boxes: impl IntoIterator<Item = B>,
    ) -> Result<GtLabels, LabelError> {
        spec.validate()?;
        if states.len() != spec.cells() {
            return Err(LabelError::LabelCount {
                got: states.len(),
                expected: spec.cells(),
                side: spec.side(),
            });
        }
        if let Some((cell, &value)) = states
            .iter()
            .enumerate()
            .find(|(_, v)| usize::from(**v) >= NUM_STATES)
        {
            return Err(LabelError::BadLabel { cell, value });
        }
        let mut stats = LabelStats::default();
        // Class painted per cell by the boxes: 0 = none, `KEEP` = only ignored boxes, else a
        // CellState index (static or dynamic; max wins).
        let mut paint = vec![0u8; states.len()];
        for (index, b) in boxes.into_iter().enumerate() {
            let b = b.borrow();
            stats.boxes_total += 1;
            if let Some(reason) = b.geometry_problem() {
                return Err(LabelError::InvalidBox {
                    index,
                    category: b.category.clone(),
                    reason,
                });
            }
            if self.cfg.labels_category(&b.category) && b.speed_mps.is_nan() {
                stats.boxes_nan_speed += 1;
            }
            let Some(state) = self.box_state(b) else {
                if self.cfg.labels_category(&b.category) {
                    // A labelled box skipped by `nan_velocity = "ignore"` changes no cell: mark
                    // its cells so that the outside-every-box rule leaves them alone too.
                    for c in cells_in_box(spec, frame, b) {
                        paint[c] = paint[c].max(KEEP);
                    }
                }
                continue;
            };
            stats.boxes_applied += 1;
            match state {
                CellState::Dynamic => stats.boxes_dynamic += 1,
                _ => stats.boxes_static += 1,
            }
            for c in cells_in_box(spec, frame, b) {
                paint[c] = paint[c].max(state as u8);
            }
        }
        let unknown = CellState::Unknown as u8;
        let dynamic = CellState::Dynamic as u8;
        let mut labels = states.to_vec();
        for (c, out) in labels.iter_mut().enumerate() {
            let s = states[c];
            if s == unknown {
                if paint[c] > KEEP {
                    stats.cells_unknown_in_boxes += 1;
                }
                continue;
            }
            if paint[c] > KEEP {
                *out = paint[c];
            } else if paint[c] == KEEP {
                // Only under ignored boxes: unchanged.
            } else if s == dynamic && self.cfg.dynamic_outside_boxes == OutsideDynamic::Static {
                *out = CellState::Static as u8;
            }
            if *out != s {
                stats.cells_changed += 1;
            }
        }
        Ok(GtLabels { labels, stats })
    }

    /// Labels hard states laid out in `frame` with boxes given in **world** coordinates (each
    /// converted with [`LabelBox::world_to_grid_frame`]): the one path from annotations to
    /// ground truth for the evaluator, the trainer's samples, the oracle and the binaries.
    /// Boxes may come borrowed or owned (`&LabelBox` or `LabelBox`), so callers that build them
    /// per cycle need no buffer of their own.
    pub fn label_states_world<B: std::borrow::Borrow<LabelBox>>(
        &self,
        spec: &GridSpec,
        frame: &GridFrame,
        states: &[u8],
        world_boxes: impl IntoIterator<Item = B>,
    ) -> Result<GtLabels, LabelError> {
        let boxes = world_boxes
            .into_iter()
            .map(|b| b.borrow().world_to_grid_frame(frame));
        self.label_states_iter(spec, frame, states, boxes)
    }

    /// Labels a DOGMap (its argmax states) with boxes in the map's frame.
    pub fn label_map(&self, map: &DogMap, boxes: &[LabelBox]) -> Result<GtLabels, LabelError> {
        self.label_states(&map.spec, &map.frame, &map.argmax_states(), boxes)
    }

    /// Labels a DOGMap with boxes given in **world** coordinates (converted into the map's frame).
    pub fn label_map_world_boxes(
        &self,
        map: &DogMap,
        world_boxes: &[LabelBox],
    ) -> Result<GtLabels, LabelError> {
        self.label_states_world(&map.spec, &map.frame, &map.argmax_states(), world_boxes)
    }
}

/// A one-hot DOGMap of hard labels (probability 1 on the label's channel, zero velocity).
pub fn one_hot_map(
    spec: GridSpec,
    frame: GridFrame,
    timestamp_us: i64,
    labels: &[u8],
) -> Result<DogMap, LabelError> {
    spec.validate()?;
    if labels.len() != spec.cells() {
        return Err(LabelError::LabelCount {
            got: labels.len(),
            expected: spec.cells(),
            side: spec.side(),
        });
    }
    let mut map = DogMap::filled(spec, frame, [0.0; NUM_STATES]);
    map.timestamp_us = timestamp_us;
    for (c, &l) in labels.iter().enumerate() {
        let s = CellState::from_index(usize::from(l))
            .ok_or(LabelError::BadLabel { cell: c, value: l })?;
        let mut p = [0.0; NUM_STATES];
        p[s.index()] = 1.0;
        map.set_probs(c, p);
    }
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dogm_core::grid::EgoPose2;

    fn ego() -> GridFrame {
        GridFrame::Ego {
            pose: EgoPose2::default(),
        }
    }

    #[test]
    fn rejects_wrong_lengths_and_values() -> Result<(), Box<dyn std::error::Error>> {
        let spec = GridSpec::new(2.0, 1.0)?;
        let l = Labeler::new(LabelerConfig::default())?;
        assert!(matches!(
            l.label_states(&spec, &ego(), &[0, 1, 2], &[]),
            Err(LabelError::LabelCount {
                got: 3,
                expected: 4,
                ..
            })
        ));
        assert!(matches!(
            l.label_states(&spec, &ego(), &[0, 1, 7, 2], &[]),
            Err(LabelError::BadLabel { cell: 2, value: 7 })
        ));
        let nan_box = LabelBox {
            center_m: [f64::NAN, 0.0],
            yaw_rad: 0.0,
            length_m: 1.0,
            width_m: 1.0,
            speed_mps: 0.0,
            category: "vehicle.car".into(),
        };
        assert!(matches!(
            l.label_states(&spec, &ego(), &[0, 1, 2, 3], &[nan_box]),
            Err(LabelError::InvalidBox { index: 0, .. })
        ));
        Ok(())
    }

    #[test]
    fn one_hot_roundtrips_through_argmax() -> Result<(), Box<dyn std::error::Error>> {
        let spec = GridSpec::new(2.0, 1.0)?;
        let labels = vec![3, 0, 1, 2];
        let m = one_hot_map(spec, ego(), 42, &labels)?;
        assert_eq!(m.argmax_states(), labels);
        assert_eq!(m.timestamp_us, 42);
        assert_eq!(m.probs(0), [0.0, 0.0, 0.0, 1.0]);
        assert!(one_hot_map(spec, ego(), 0, &[0, 1, 4, 0]).is_err());
        Ok(())
    }
}
