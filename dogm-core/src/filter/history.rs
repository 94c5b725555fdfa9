//! The last K DOGMaps, aligned into the *current* ego view: the corrector's input stack.
//!
//! [`History`] is a ring buffer of probability planes (allocated once, `capacity × 4 × cells`
//! f32) together with the frame each map was laid out in. [`History::stack_into`] writes the `k`
//! newest maps, newest first, as a `4·k × side × side` channel-major stack in the ego-rotated view
//! of a given pose (nearest-neighbour resampling, [`crate::filter::view`]): map `i` occupies
//! channels `4i..4i+4` (unknown, free, static, dynamic). Cells that lay outside an older grid,
//! and slots beyond the number of stored maps, hold the prior. This is exactly the layout of
//! [`crate::corrector::Corrector::correct`]'s `stack`.
//!
//! The engine keeps one internally (the newest entry is the current cycle, the older ones are
//! previous *outputs*, i.e. fused maps when a corrector runs); the trainer can keep its own to
//! build training inputs from any sequence of maps.

use rayon::prelude::*;

use crate::error::FilterError;
use crate::filter::par::CELL_CHUNK;
use crate::filter::view::resample_probs;
use crate::grid::{DogMap, EgoPose2, GridFrame, GridSpec, NUM_STATES};

/// `dst.copy_from_slice(src)` in parallel chunks (a map is several MB; the copy runs every
/// cycle).
fn par_copy(dst: &mut [f32], src: &[f32]) {
    dst.par_chunks_mut(CELL_CHUNK)
        .zip(src.par_chunks(CELL_CHUNK))
        .for_each(|(d, s)| d.copy_from_slice(s));
}

#[derive(Debug, Clone)]
struct Entry {
    frame: GridFrame,
    timestamp_us: i64,
    planes: Vec<f32>,
}

/// Ring buffer of the last maps (see module doc).
#[derive(Debug, Clone)]
pub struct History {
    spec: GridSpec,
    prior: [f32; NUM_STATES],
    entries: Vec<Entry>,
    /// Index of the newest entry.
    head: usize,
    len: usize,
}

impl History {
    /// An empty history for `capacity` maps (at least 1) of grid `spec`; `prior` fills gaps.
    pub fn new(spec: GridSpec, capacity: usize, prior: [f32; NUM_STATES]) -> Self {
        let capacity = capacity.max(1);
        let entries = (0..capacity)
            .map(|_| Entry {
                frame: GridFrame::World {
                    origin_cell: [0, 0],
                },
                timestamp_us: 0,
                planes: vec![0.0; NUM_STATES * spec.cells()],
            })
            .collect();
        History {
            spec,
            prior,
            entries,
            head: 0,
            len: 0,
        }
    }

    /// Grid geometry.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// Most maps kept.
    pub fn capacity(&self) -> usize {
        self.entries.len()
    }

    /// Maps currently stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no map is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every map.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    fn check(&self, spec: &GridSpec, planes: &[f32]) -> Result<(), FilterError> {
        if *spec != self.spec || planes.len() != NUM_STATES * self.spec.cells() {
            return Err(FilterError::Shape(format!(
                "history holds {:?} maps ({} values), got {:?} with {} values",
                self.spec,
                NUM_STATES * self.spec.cells(),
                spec,
                planes.len()
            )));
        }
        Ok(())
    }

    /// Appends a copy of `map`'s probability planes (dropping the oldest when full).
    pub fn push(&mut self, map: &DogMap) -> Result<(), FilterError> {
        self.push_planes(&map.spec, map.frame, map.timestamp_us, &map.planes)
    }

    /// Appends raw `4 × cells` channel-major planes laid out in `frame`.
    pub fn push_planes(
        &mut self,
        spec: &GridSpec,
        frame: GridFrame,
        timestamp_us: i64,
        planes: &[f32],
    ) -> Result<(), FilterError> {
        self.check(spec, planes)?;
        let slot = self.begin_push(frame, timestamp_us);
        par_copy(slot, planes);
        Ok(())
    }

    /// Starts a new newest entry (dropping the oldest when full) laid out in `frame` and returns
    /// its `4 × cells` planes, which the caller must fill (the engine writes them from inside
    /// its update pass instead of copying the finished map).
    pub(crate) fn begin_push(&mut self, frame: GridFrame, timestamp_us: i64) -> &mut [f32] {
        self.head = if self.len == 0 {
            0
        } else {
            (self.head + 1) % self.entries.len()
        };
        self.len = (self.len + 1).min(self.entries.len());
        let e = &mut self.entries[self.head];
        e.frame = frame;
        e.timestamp_us = timestamp_us;
        &mut e.planes
    }

    /// Replaces the newest map (e.g. with the fused version of the current cycle).
    pub fn replace_latest(&mut self, map: &DogMap) -> Result<(), FilterError> {
        self.check(&map.spec, &map.planes)?;
        if self.len == 0 {
            return self.push(map);
        }
        let e = &mut self.entries[self.head];
        e.frame = map.frame;
        e.timestamp_us = map.timestamp_us;
        par_copy(&mut e.planes, &map.planes);
        Ok(())
    }

    /// Frame and timestamp of the `i`-th newest map (0 = newest).
    pub fn frame_of(&self, i: usize) -> Option<(GridFrame, i64)> {
        (i < self.len).then(|| {
            let e = &self.entries[self.slot(i)];
            (e.frame, e.timestamp_us)
        })
    }

    fn slot(&self, i: usize) -> usize {
        let cap = self.entries.len();
        (self.head + cap - i) % cap
    }

    /// Writes the `k` newest maps, newest first, aligned into the ego view at `pose`, into `out`
    /// (`4·k × cells`); missing maps and cells are the prior.
    pub fn stack_into(
        &self,
        pose: &EgoPose2,
        k: usize,
        out: &mut [f32],
    ) -> Result<(), FilterError> {
        let n4 = NUM_STATES * self.spec.cells();
        if out.len() != k * n4 {
            return Err(FilterError::Shape(format!(
                "stack buffer has {} values, {k} maps need {}",
                out.len(),
                k * n4
            )));
        }
        let to = GridFrame::Ego { pose: *pose };
        for (i, block) in out.chunks_mut(n4).enumerate() {
            if i < self.len {
                let e = &self.entries[self.slot(i)];
                resample_probs(&self.spec, &e.frame, &e.planes, &to, block, self.prior);
            } else {
                let n = self.spec.cells();
                for (s, plane) in block.chunks_mut(n).enumerate() {
                    plane.fill(self.prior[s]);
                }
            }
        }
        Ok(())
    }

    /// Allocating convenience around [`Self::stack_into`].
    pub fn stack(&self, pose: &EgoPose2, k: usize) -> Vec<f32> {
        let mut out = vec![0.0; k * NUM_STATES * self.spec.cells()];
        // The buffer is sized right, so this cannot fail.
        let _ = self.stack_into(pose, k, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_keeps_newest_first() -> Result<(), Box<dyn std::error::Error>> {
        let spec = GridSpec::new(2.0, 1.0)?;
        let mut h = History::new(spec, 2, [0.25; 4]);
        let frame = GridFrame::World {
            origin_cell: [-1, -1],
        };
        for t in 0..3 {
            let mut m = DogMap::filled(spec, frame, [0.25; 4]);
            m.timestamp_us = t;
            m.planes[0] = t as f32;
            h.push(&m)?;
        }
        assert_eq!(h.len(), 2);
        assert_eq!(h.frame_of(0).map(|f| f.1), Some(2));
        assert_eq!(h.frame_of(1).map(|f| f.1), Some(1));
        let pose = EgoPose2::default();
        let s = h.stack(&pose, 3);
        // ego cell (0,0) centre (−0.5, −0.5) = world cell (−1, −1) = grid cell (0, 0).
        assert_eq!(s[0], 2.0);
        assert_eq!(s[16], 1.0);
        assert_eq!(s[32], 0.25); // missing third map = prior
        Ok(())
    }
}
