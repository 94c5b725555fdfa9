//! [`NetCorrector`]: the network behind dogm-core's [`Corrector`] seam.
//!
//! dogm-core keeps the history of its maps, aligns the last K into the current ego view and
//! hands the stacked `4K × side × side` buffer to [`Corrector::correct`]; this runs the network
//! on the selected device and writes the per-cell softmax probabilities (`4 × side × side`,
//! channel-major) that dogm-core's heuristic fusion (paper Table I) merges back.

use burn::prelude::*;
use burn::tensor::activation::softmax;

use crate::checkpoint::{LoadedCheckpoint, load_checkpoint_for};
use crate::device::DeviceChoice;
use crate::error::NetError;
use crate::loss::ClassWeights;
use crate::model::{DogmUNet, stacks_to_tensor, tensor_to_vec};
use dogm_core::corrector::Corrector;
use dogm_core::error::CorrectorError;
use dogm_core::grid::{GridSpec, NUM_STATES};

/// A trained network used as the hybrid DOGM's state corrector.
#[derive(Debug)]
pub struct NetCorrector {
    model: DogmUNet,
    device: Device,
    grid: GridSpec,
    /// `ln w_c` of the class weights (prior correction), if it is on.
    log_weights: Option<[f32; NUM_STATES]>,
    /// τ: `τ · ln w_c` is subtracted from the logits before the softmax.
    prior_strength: f32,
}

impl NetCorrector {
    /// Wraps a network for a run on `grid` (the model is switched to inference mode, its
    /// BatchNorms are folded into the convolutions — [`DogmUNet::fold_batch_norm`], 17 % faster
    /// at 256², logits within 2e-5 — and it is moved to `device`).
    pub fn new(model: DogmUNet, grid: GridSpec, device: Device) -> Self {
        let device = device.without_autodiff();
        let model = model.valid().fold_batch_norm().to_device(&device);
        NetCorrector {
            model,
            device,
            grid,
            log_weights: None,
            prior_strength: 1.0,
        }
    }

    /// Undoes the prior shift of a network trained with class weights `weights`: the
    /// probabilities become `softmax(logits − ln w)` (see `LossConfig::prior_correction`).
    /// Classes with a weight of 0 (ignored in the loss) or a non-finite weight are left as they
    /// are.
    pub fn with_prior_correction(mut self, weights: &ClassWeights) -> Self {
        let mut offset = [0.0f32; NUM_STATES];
        for (o, &w) in offset.iter_mut().zip(weights.weights.iter()) {
            if w > 0.0 && w.is_finite() {
                *o = w.ln();
            }
        }
        self.log_weights = Some(offset);
        self
    }

    /// Applies `[net.loss]`'s prior-correction settings to a corrector whose offsets are those of
    /// its class weights ([`Self::with_prior_correction`], or [`Self::from_checkpoint`]): off
    /// with `prior_correction = false`, else the offsets scaled by `prior_correction_strength`
    /// (τ: `softmax(logits − τ·ln w)`; τ replaces, never compounds, an earlier one). The
    /// trainer's loop, the evaluator and `infer` all go through here.
    pub fn with_loss_config(mut self, loss: &crate::config::LossConfig) -> Self {
        if !loss.prior_correction {
            self.log_weights = None;
        }
        self.prior_strength = loss.prior_correction_strength;
        self
    }

    /// Plain `softmax(logits)` (no prior correction).
    pub fn without_prior_correction(mut self) -> Self {
        self.log_weights = None;
        self
    }

    /// The logit offsets `τ · ln w` of the prior correction, if it is on.
    pub fn prior_correction(&self) -> Option<[f32; NUM_STATES]> {
        self.log_weights
            .map(|lw| lw.map(|v| v * self.prior_strength))
    }

    /// Loads a checkpoint for a run on `grid` with K = `history_len` (a checkpoint trained for
    /// another grid or K is refused with the differences listed) onto `device`. The class
    /// weights in its metadata switch the prior correction on
    /// ([`Self::without_prior_correction`] turns it off).
    pub fn from_checkpoint(
        dir: &std::path::Path,
        grid: GridSpec,
        history_len: usize,
        device: DeviceChoice,
    ) -> Result<Self, NetError> {
        let dev = device.device()?;
        let LoadedCheckpoint {
            model, metadata, ..
        } = load_checkpoint_for(dir, &dev, &grid, history_len)?;
        let c = Self::new(model, grid, dev);
        Ok(match &metadata.class_weights {
            Some(w) => c.with_prior_correction(w),
            None => c,
        })
    }

    /// The network.
    pub fn model(&self) -> &DogmUNet {
        &self.model
    }

    /// Class probabilities for one stack (`4K × side × side` → `4 × side × side`).
    pub fn probabilities(&self, stack: &[f32], side: usize) -> Result<Vec<f32>, NetError> {
        let x = stacks_to_tensor(stack, 1, self.model.arch.in_channels(), side, &self.device)?;
        let Some(offset) = self.prior_correction() else {
            return tensor_to_vec(softmax(self.model.forward(x), 1), "probabilities");
        };
        // Prior correction on the host: 4 × side² values, negligible next to the network.
        let mut logits = tensor_to_vec(self.model.forward(x), "logits")?;
        let cells = side * side;
        if logits.len() != NUM_STATES * cells {
            return Err(NetError::Shape {
                what: "logits".into(),
                expected: format!("4 × {side} × {side}"),
                found: format!("{} values", logits.len()),
            });
        }
        for c in 0..cells {
            let mut z = [0.0f32; NUM_STATES];
            for (k, zk) in z.iter_mut().enumerate() {
                *zk = logits[k * cells + c] - offset[k];
            }
            let m = z.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mut sum = 0.0f32;
            for zk in &mut z {
                *zk = (*zk - m).exp();
                sum += *zk;
            }
            for (k, zk) in z.iter().enumerate() {
                logits[k * cells + c] = zk / sum;
            }
        }
        Ok(logits)
    }
}

impl Corrector for NetCorrector {
    fn history_len(&self) -> usize {
        self.model.arch.history_len
    }

    fn correct(
        &mut self,
        spec: &GridSpec,
        stack: &[f32],
        probs_out: &mut [f32],
    ) -> Result<(), CorrectorError> {
        let side = spec.side();
        if side != self.grid.side() {
            return Err(CorrectorError(format!(
                "grid mismatch: the network was set up for {0}×{0} cells, the engine passes {1}×{1}",
                self.grid.side(),
                side
            )));
        }
        if probs_out.len() != NUM_STATES * side * side {
            return Err(CorrectorError(format!(
                "probs_out has {} values, expected 4 × {side} × {side} = {}",
                probs_out.len(),
                NUM_STATES * side * side
            )));
        }
        let probs = self
            .probabilities(stack, side)
            .map_err(|e| CorrectorError(e.to_string()))?;
        probs_out.copy_from_slice(&probs);
        Ok(())
    }
}
