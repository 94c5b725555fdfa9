//! Class-weighted cross-entropy with an ignore mask (paper §III-B.3: "Cross-Entropy loss function
//! coupled with weight balancing").
//!
//! `loss = Σ_cells w[y]·m·(−log softmax(z)[y]) / Σ_cells w[y]·m`, where `y` is the target state,
//! `w` the class weights ([`ClassWeights`]) and `m` = 0 for ignored cells (target unknown, with
//! `ignore_unknown`), else 1. Without a mask this equals PyTorch's
//! `CrossEntropyLoss(weight=w)` (weighted mean) and burn's `CrossEntropyLoss` with weights.
//!
//! burn's `CrossEntropyLoss` has no `ignore_index`, so the loss is written out: the per-cell
//! weights `w[y]·m` are built on the host from the `u8` targets as a one-hot `[B, 4, H, W]` map
//! (the targets live on the host anyway), and the device computes
//! `−Σ(log_softmax(z, 1) ⊙ map) / Σ map`. Nothing in it depends on the backend.

use burn::prelude::*;
use burn::tensor::activation::log_softmax;
use serde::{Deserialize, Serialize};

use crate::config::{LossConfig, WeightScheme};
use crate::error::NetError;
use dogm_core::grid::{CellState, NUM_STATES};

/// Label frequencies of a training set, per cell state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelCounts {
    /// Cells per state, in channel order (unknown, free, static, dynamic).
    pub counts: [u64; NUM_STATES],
}

impl LabelCounts {
    /// Adds one label grid (values `0..4`).
    pub fn add(&mut self, labels: &[u8]) -> Result<(), NetError> {
        for (i, &l) in labels.iter().enumerate() {
            let slot = self
                .counts
                .get_mut(usize::from(l))
                .ok_or_else(|| NetError::BadLabel {
                    what: "label grid".into(),
                    index: i,
                    label: l,
                })?;
            *slot += 1;
        }
        Ok(())
    }

    /// Total cells counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }
}

/// Per-class loss weights, as written into a checkpoint's `metadata.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassWeights {
    /// Weight per state in channel order; the unknown weight is 0 when `ignore_unknown`.
    pub weights: [f32; NUM_STATES],
    /// How they were derived.
    pub scheme: WeightScheme,
    /// Whether unknown targets are excluded from the loss.
    pub ignore_unknown: bool,
    /// The label counts they were derived from (all zero for `scheme = none`).
    pub counts: LabelCounts,
}

impl ClassWeights {
    /// Derives weights from label counts.
    ///
    /// Only the classes that take part in the loss (all four, or three with `ignore_unknown`)
    /// are used. With `f_c = n_c / N` over those classes:
    /// - `inverse`: `w_c = 1 / (C · f_c)` (so `Σ f_c w_c = 1`);
    /// - `median_frequency`: `w_c = median(f) / f_c` over the classes present;
    /// - `none`: `w_c = 1`.
    ///
    /// A participating class with no cells gets `max_class_weight` (it is treated as the
    /// rarest); every weight is clipped to `max_class_weight`.
    pub fn from_counts(counts: &LabelCounts, cfg: &LossConfig) -> Self {
        let first = usize::from(cfg.ignore_unknown);
        let part: Vec<usize> = (first..NUM_STATES).collect();
        let n: u64 = part.iter().map(|&c| counts.counts[c]).sum();
        let mut weights = [0.0f32; NUM_STATES];
        let freq = |c: usize| counts.counts[c] as f64 / n.max(1) as f64;
        match cfg.weighting {
            WeightScheme::None => part.iter().for_each(|&c| weights[c] = 1.0),
            WeightScheme::Inverse => {
                let k = part.len() as f64;
                for &c in &part {
                    let f = freq(c);
                    weights[c] = if f > 0.0 {
                        (1.0 / (k * f)) as f32
                    } else {
                        f32::INFINITY
                    };
                }
            }
            WeightScheme::MedianFrequency => {
                let mut present: Vec<f64> =
                    part.iter().map(|&c| freq(c)).filter(|f| *f > 0.0).collect();
                present.sort_by(f64::total_cmp);
                let median = match present.len() {
                    0 => 1.0,
                    l if l % 2 == 1 => present[l / 2],
                    l => 0.5 * (present[l / 2 - 1] + present[l / 2]),
                };
                for &c in &part {
                    let f = freq(c);
                    weights[c] = if f > 0.0 {
                        (median / f) as f32
                    } else {
                        f32::INFINITY
                    };
                }
            }
        }
        for w in weights.iter_mut() {
            *w = w.min(cfg.max_class_weight);
        }
        ClassWeights {
            weights,
            scheme: cfg.weighting,
            ignore_unknown: cfg.ignore_unknown,
            counts: if cfg.weighting == WeightScheme::None {
                LabelCounts::default()
            } else {
                *counts
            },
        }
    }

    /// Weights 1 for every participating class (no label statistics needed).
    pub fn uniform(ignore_unknown: bool) -> Self {
        let mut weights = [1.0; NUM_STATES];
        if ignore_unknown {
            weights[CellState::Unknown.index()] = 0.0;
        }
        ClassWeights {
            weights,
            scheme: WeightScheme::None,
            ignore_unknown,
            counts: LabelCounts::default(),
        }
    }

    /// Per-cell loss-weight map for `targets` (`b × h × w` labels, row-major per sample):
    /// a one-hot `b × 4 × h × w` buffer holding `w[y]` in the target's channel, and its sum.
    pub fn weight_map(
        &self,
        targets: &[u8],
        b: usize,
        h: usize,
        w: usize,
    ) -> Result<(Vec<f32>, f64), NetError> {
        let cells = h * w;
        if targets.len() != b * cells {
            return Err(NetError::Shape {
                what: "targets".into(),
                expected: format!("{b} × {h} × {w} = {} labels", b * cells),
                found: format!("{} labels", targets.len()),
            });
        }
        let mut map = vec![0.0f32; b * NUM_STATES * cells];
        let mut sum = 0.0f64;
        for (i, &y) in targets.iter().enumerate() {
            let wy = *self
                .weights
                .get(usize::from(y))
                .ok_or_else(|| NetError::BadLabel {
                    what: "targets".into(),
                    index: i,
                    label: y,
                })?;
            let (s, c) = (i / cells, i % cells);
            map[(s * NUM_STATES + usize::from(y)) * cells + c] = wy;
            sum += f64::from(wy);
        }
        Ok((map, sum))
    }
}

/// The weighted, masked cross-entropy of `logits` (`[B, 4, H, W]`) against a weight map from
/// [`ClassWeights::weight_map`] uploaded as a `[B, 4, H, W]` tensor. Returns a 1-element tensor.
pub fn weighted_cross_entropy(
    logits: Tensor<4>,
    weight_map: Tensor<4>,
    weight_sum: f64,
) -> Result<Tensor<1>, NetError> {
    if !(weight_sum > 0.0 && weight_sum.is_finite()) {
        return Err(NetError::EmptyLoss);
    }
    let logp = log_softmax(logits, 1);
    Ok((logp * weight_map).sum().mul_scalar(-1.0 / weight_sum))
}

/// Convenience: the loss of host logits against host targets (used by tests and evaluation).
pub fn loss_host(
    logits: Tensor<4>,
    targets: &[u8],
    weights: &ClassWeights,
) -> Result<Tensor<1>, NetError> {
    let [b, _, h, w] = logits.dims();
    let (map, sum) = weights.weight_map(targets, b, h, w)?;
    let device = logits.device();
    let map = Tensor::<4>::from_data(TensorData::new(map, [b, NUM_STATES, h, w]), &device);
    weighted_cross_entropy(logits, map, sum)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::loss::CrossEntropyLossConfig;
    use burn::tensor::Distribution;

    fn counts(c: [u64; 4]) -> LabelCounts {
        LabelCounts { counts: c }
    }

    #[test]
    fn inverse_and_median_frequency_by_hand() {
        // Hand values: with ignore_unknown the classes are free/static/dynamic = 600/300/100,
        // f = 0.6/0.3/0.1. Inverse: 1/(3f) = 0.5556/1.1111/3.3333. Median f = 0.3:
        // median-frequency = 0.5/1/3.
        let c = counts([5000, 600, 300, 100]);
        let mut cfg = LossConfig {
            weighting: WeightScheme::Inverse,
            ..LossConfig::default()
        };
        let w = ClassWeights::from_counts(&c, &cfg).weights;
        let expect = [0.0, 1.0 / 1.8, 1.0 / 0.9, 1.0 / 0.3];
        for (a, b) in w.iter().zip(expect) {
            assert!((a - b).abs() < 1e-5, "{w:?}");
        }
        cfg.weighting = WeightScheme::MedianFrequency;
        let w = ClassWeights::from_counts(&c, &cfg).weights;
        for (a, b) in w.iter().zip([0.0, 0.5, 1.0, 3.0]) {
            assert!((a - b).abs() < 1e-5, "{w:?}");
        }
        // Absent class → max weight; clipping.
        cfg.max_class_weight = 2.0;
        let w = ClassWeights::from_counts(&counts([10, 10, 10, 0]), &cfg).weights;
        assert_eq!(w, [0.0, 1.0, 1.0, 2.0]);
        // Unknown takes part when not ignored.
        cfg.ignore_unknown = false;
        cfg.weighting = WeightScheme::None;
        assert_eq!(ClassWeights::from_counts(&c, &cfg).weights, [1.0; 4]);
    }

    #[test]
    fn bad_labels_are_reported() {
        let mut c = LabelCounts::default();
        assert!(matches!(
            c.add(&[0, 1, 7]),
            Err(NetError::BadLabel {
                index: 2,
                label: 7,
                ..
            })
        ));
        let w = ClassWeights::uniform(true);
        assert!(matches!(
            w.weight_map(&[0, 9], 1, 1, 2),
            Err(NetError::BadLabel { index: 1, .. })
        ));
        assert!(matches!(
            w.weight_map(&[0, 1, 1], 1, 1, 2),
            Err(NetError::Shape { .. })
        ));
    }

    #[test]
    fn matches_burn_weighted_cross_entropy_without_mask() -> Result<(), NetError> {
        let dev = Device::flex();
        dev.seed(3);
        let (b, h, w) = (2, 3, 5);
        let logits = Tensor::<4>::random([b, 4, h, w], Distribution::Normal(0.0, 2.0), &dev);
        let targets: Vec<u8> = (0..b * h * w).map(|i| (i * 7 % 4) as u8).collect();
        let cfg = LossConfig {
            ignore_unknown: false,
            ..LossConfig::default()
        };
        let weights = ClassWeights::from_counts(&counts([4, 8, 2, 1]), &cfg);
        let ours: f32 = loss_host(logits.clone(), &targets, &weights)?.into_scalar();

        let ce = CrossEntropyLossConfig::new()
            .with_weights(Some(weights.weights.to_vec()))
            .init(&dev);
        let flat = logits.permute([0, 2, 3, 1]).reshape([b * h * w, 4]);
        let t = Tensor::<1, Int>::from_data(
            TensorData::new(
                targets.iter().map(|&t| i64::from(t)).collect::<Vec<_>>(),
                [b * h * w],
            ),
            &dev,
        );
        let theirs: f32 = ce.forward(flat, t).into_scalar();
        assert!((ours - theirs).abs() < 1e-5, "ours {ours} burn {theirs}");
        Ok(())
    }

    #[test]
    fn ignored_cells_change_neither_loss_nor_gradient() -> Result<(), NetError> {
        let dev = Device::flex().autodiff();
        dev.seed(4);
        let (h, w) = (4, 4);
        let targets: Vec<u8> = (0..h * w).map(|i| (i % 4) as u8).collect(); // every 4th unknown
        let weights = ClassWeights::uniform(true);
        let base = Tensor::<4>::random([1, 4, h, w], Distribution::Normal(0.0, 1.0), &dev);
        // Perturb the logits only at cells whose target is unknown (cells 0, 4, 8, 12).
        let mut bump = vec![0.0f32; 4 * h * w];
        for cell in (0..h * w).step_by(4) {
            for ch in 0..4 {
                bump[ch * h * w + cell] = 5.0 * (ch as f32 + 1.0);
            }
        }
        let bumped =
            base.clone() + Tensor::<4>::from_data(TensorData::new(bump, [1, 4, h, w]), &dev);
        let a = base.clone().require_grad();
        let la = loss_host(a.clone(), &targets, &weights)?;
        let lb: f32 = loss_host(bumped, &targets, &weights)?.into_scalar();
        let la_val: f32 = la.clone().into_scalar();
        assert!((la_val - lb).abs() < 1e-6, "{la_val} vs {lb}");

        // The gradient at ignored cells is exactly zero, and non-zero elsewhere.
        let g = la.backward();
        let grad = a
            .grad(&g)
            .map(|t| t.into_data().try_into_vec_as::<f32>().unwrap_or_default());
        let grad = grad.unwrap_or_default();
        assert_eq!(grad.len(), 4 * h * w);
        for cell in 0..h * w {
            let mag: f32 = (0..4).map(|ch| grad[ch * h * w + cell].abs()).sum();
            if cell % 4 == 0 {
                assert_eq!(mag, 0.0, "cell {cell}");
            } else {
                assert!(mag > 0.0, "cell {cell}");
            }
        }

        // Hand value: uniform logits → loss = ln 4 whatever the targets.
        let flat = Tensor::<4>::zeros([1, 4, h, w], &dev);
        let l: f32 = loss_host(flat, &targets, &weights)?.into_scalar();
        assert!((l - 4.0f32.ln()).abs() < 1e-6);

        // All targets ignored → typed error.
        let all_unknown = vec![0u8; h * w];
        assert!(matches!(
            loss_host(base, &all_unknown, &weights),
            Err(NetError::EmptyLoss)
        ));
        Ok(())
    }
}
