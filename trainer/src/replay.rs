//! Training samples and the experience-replay buffer across stages.

use std::collections::BTreeMap;

use rand::Rng;
use rand::seq::SliceRandom;

/// One training sample: the network input stack and the labeler's ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// `4·K × side × side` f32 input stack (see `dogm_core::corrector::Corrector`).
    pub stack: Vec<f32>,
    /// `side × side` ground-truth labels (channel indices 0..4).
    pub target: Vec<u8>,
    /// Stage that generated it (1-based).
    pub stage: usize,
    /// Scene name.
    pub scene: String,
    /// Cycle timestamp (µs).
    pub timestamp_us: i64,
}

/// The replay buffer: all samples of the current stage plus a share of earlier ones.
#[derive(Debug, Default)]
pub struct ReplayBuffer {
    samples: Vec<Sample>,
}

impl ReplayBuffer {
    /// Adds a new stage's samples. Before that, each earlier stage's samples are thinned to
    /// `ceil(keep · n_stage)` by a seeded shuffle (stage by stage, in stage order), so a stage's
    /// share after `j` later stages is `keep^j`, rounded up (keep = 1 keeps everything, keep = 0
    /// trains on the newest stage alone).
    pub fn add_stage<R: Rng>(&mut self, new: Vec<Sample>, keep: f64, rng: &mut R) {
        let keep = keep.clamp(0.0, 1.0);
        if keep < 1.0 && !self.samples.is_empty() {
            let mut by_stage: BTreeMap<usize, Vec<Sample>> = BTreeMap::new();
            for s in self.samples.drain(..) {
                by_stage.entry(s.stage).or_default().push(s);
            }
            for (_, mut group) in by_stage {
                let n_keep = (keep * group.len() as f64).ceil() as usize;
                group.shuffle(rng);
                group.truncate(n_keep);
                self.samples.extend(group);
            }
            // Restore a stable order (stage, scene, time) so epochs do not depend on history.
            self.samples.sort_by(|a, b| {
                (a.stage, &a.scene, a.timestamp_us).cmp(&(b.stage, &b.scene, b.timestamp_us))
            });
        }
        self.samples.extend(new);
    }

    /// All samples held.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Label counts over the whole buffer (for class weights), index = channel.
    pub fn label_counts(&self) -> [u64; 4] {
        let mut counts = [0u64; 4];
        for s in &self.samples {
            for &l in &s.target {
                if let Some(c) = counts.get_mut(usize::from(l)) {
                    *c += 1;
                }
            }
        }
        counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn samples(stage: usize, n: usize) -> Vec<Sample> {
        (0..n)
            .map(|i| Sample {
                stack: vec![0.0; 4],
                target: vec![(i % 4) as u8],
                stage,
                scene: format!("s{i}"),
                timestamp_us: i as i64,
            })
            .collect()
    }

    #[test]
    fn replay_keeps_the_configured_share() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let mut b = ReplayBuffer::default();
        b.add_stage(samples(1, 10), 0.5, &mut rng);
        assert_eq!(b.len(), 10);
        b.add_stage(samples(2, 10), 0.5, &mut rng);
        assert_eq!(b.len(), 15);
        assert_eq!(b.samples().iter().filter(|s| s.stage == 1).count(), 5);
        b.add_stage(samples(3, 4), 0.0, &mut rng);
        assert_eq!(b.len(), 4);
        assert_eq!(b.label_counts(), [1, 1, 1, 1]);
    }

    #[test]
    fn every_earlier_stage_keeps_its_own_share() {
        // Stages of 10 and 2 samples, keep ½: exactly 5 and 1 survive the next stage (thinning
        // the mixed buffer could drop the small stage entirely).
        for seed in 0..20 {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let mut b = ReplayBuffer::default();
            b.add_stage(samples(1, 10), 0.5, &mut rng);
            b.add_stage(samples(2, 2), 0.5, &mut rng);
            b.add_stage(samples(3, 6), 0.5, &mut rng);
            let count = |st| b.samples().iter().filter(|s| s.stage == st).count();
            assert_eq!((count(1), count(2), count(3)), (3, 1, 6), "seed {seed}");
        }
    }
}
