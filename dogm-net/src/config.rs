//! The `[net]` section of a run config: network architecture and loss. The backend and the seed
//! of a training run are the trainer's (`[train] device`, `[train] seed`); the inference binaries
//! take `--device`.
//!
//! ```toml
//! [net.arch]
//! history_len = 4          # K maps → 4·K input channels
//! base_width = 32
//! depth = 4
//! stem = "space_to_depth"  # none | space_to_depth | strided_conv
//! norm = "batch"           # batch | none
//! dropout = 0.1
//!
//! [net.loss]
//! weighting = "median_frequency"   # none | inverse | median_frequency
//! ignore_unknown = true
//! max_class_weight = 50.0
//! ```
//!
//! Every field has a default (given in its doc); a missing section means all defaults.
//! [`NetConfig::validate`] checks ranges and returns `ConfigError::Invalid { key, message }` with
//! the dotted key (`net.arch.depth`).

use dogm_core::error::ConfigError;
use serde::{Deserialize, Serialize};

/// The `[net]` section.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetConfig {
    /// Network architecture (`[net.arch]`).
    pub arch: ArchConfig,
    /// Loss (`[net.loss]`).
    pub loss: LossConfig,
}

impl NetConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.arch.validate()?;
        self.loss.validate()
    }
}

/// How the network reaches half resolution before its first 3×3 convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stem {
    /// No stem: the first encoder level runs at full resolution (a plain U-Net).
    None,
    /// Space-to-depth by 2 (PyTorch `pixel_unshuffle(2)`): `4K × H × W → 16K × H/2 × W/2`,
    /// lossless; the head predicts 4 sub-cells per half-resolution cell and
    /// depth-to-space (`pixel_shuffle(2)`) restores full resolution.
    SpaceToDepth,
    /// A 3×3 stride-2 convolution `4K → base_width` (padding 1); same head as `SpaceToDepth`.
    StridedConv,
}

impl Stem {
    /// Resolution factor of the stem (1 or 2).
    pub fn factor(self) -> usize {
        match self {
            Stem::None => 1,
            Stem::SpaceToDepth | Stem::StridedConv => 2,
        }
    }
}

/// Normalisation after each 3×3 convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Norm {
    /// BatchNorm (convolutions then carry no bias).
    Batch,
    /// None (convolutions carry a bias).
    None,
}

/// How 3×3 convolutions, 1×1 convolutions and the 2×2 up-convolutions are computed.
///
/// All variants compute the same function from the same parameters (tested); they differ only
/// in speed. burn-flex 0.22.1 has no backward convolution of its own: its weight gradient falls
/// back to a generic routine that is very slow on high-resolution, few-channel layers
/// (`shared/spec/burn.md` §2). `Gemm` expresses every convolution as im2col (pad + 9 shifted
/// slices) followed by a matrix product, so the backward pass runs through gemm instead;
/// `Hybrid` keeps burn's convolution for the forward value and the input gradient and takes only
/// the weight gradient through im2col + gemm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConvImpl {
    /// `Native` in training and inference: on the default network (space-to-depth stem, so no
    /// few-channel full-resolution layer) a flex training step with native convolutions measured
    /// 1–13 % faster than `Hybrid`, with less than half the peak memory
    /// (`docs/measurements/2026-12-15-net.md`).
    Auto,
    /// burn's `conv2d` / `conv_transpose2d` always.
    Native,
    /// im2col + matmul always.
    Gemm,
    /// 3×3: native forward and input gradient, im2col + gemm weight gradient; 1×1 and 2×2
    /// up-convolutions: matmul.
    Hybrid,
}

/// Network architecture. Written verbatim into a checkpoint's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArchConfig {
    /// K: maps in the input stack (current + K−1 previous) → `4·K` input channels. Default 4.
    pub history_len: usize,
    /// Channels of the first encoder level; level `l` has `base_width · 2^l`. Default 32.
    pub base_width: usize,
    /// Down-sampling steps inside the U-Net (after the stem). Default 4.
    pub depth: usize,
    /// Upper bound on any level's width (the bottleneck included). Default 256.
    pub max_width: usize,
    /// Full-resolution stem. Default `space_to_depth`.
    pub stem: Stem,
    /// Normalisation. Default `batch`.
    pub norm: Norm,
    /// Dropout probability applied to the bottleneck while training, in `[0, 1)`. Default 0.1.
    pub dropout: f64,
    /// BatchNorm momentum (burn convention: weight of the new batch statistic). Default 0.1.
    pub bn_momentum: f64,
    /// Convolution implementation. Default `auto`. Not part of the function the net computes.
    pub conv_impl: ConvImpl,
}

impl Default for ArchConfig {
    fn default() -> Self {
        ArchConfig {
            history_len: 4,
            base_width: 32,
            depth: 4,
            max_width: 256,
            stem: Stem::SpaceToDepth,
            norm: Norm::Batch,
            dropout: 0.1,
            bn_momentum: 0.1,
            conv_impl: ConvImpl::Auto,
        }
    }
}

impl ArchConfig {
    /// Input channels, `4·K`.
    pub fn in_channels(&self) -> usize {
        dogm_core::grid::NUM_STATES * self.history_len
    }

    /// Width of encoder level `l` (`0..=depth`, `depth` = bottleneck).
    pub fn width(&self, level: usize) -> usize {
        let w = self.base_width.saturating_mul(1usize << level.min(30));
        w.min(self.max_width)
    }

    /// The grid side is padded up to a multiple of this (`stem factor · 2^depth`).
    pub fn side_multiple(&self) -> usize {
        self.stem.factor() << self.depth
    }

    /// Side after padding.
    pub fn padded_side(&self, side: usize) -> usize {
        side.div_ceil(self.side_multiple()) * self.side_multiple()
    }

    /// Range checks.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=16).contains(&self.history_len) {
            return Err(invalid(
                "net.arch.history_len",
                format!("must be in 1..=16, got {}", self.history_len),
            ));
        }
        if !(1..=1024).contains(&self.base_width) {
            return Err(invalid(
                "net.arch.base_width",
                format!("must be in 1..=1024, got {}", self.base_width),
            ));
        }
        if !(1..=6).contains(&self.depth) {
            return Err(invalid(
                "net.arch.depth",
                format!("must be in 1..=6, got {}", self.depth),
            ));
        }
        if self.max_width < self.base_width || self.max_width > 4096 {
            return Err(invalid(
                "net.arch.max_width",
                format!(
                    "must be in base_width ({})..=4096, got {}",
                    self.base_width, self.max_width
                ),
            ));
        }
        if !(self.dropout.is_finite() && (0.0..1.0).contains(&self.dropout)) {
            return Err(invalid(
                "net.arch.dropout",
                format!("must be in [0, 1), got {}", self.dropout),
            ));
        }
        if !(self.bn_momentum.is_finite() && self.bn_momentum > 0.0 && self.bn_momentum <= 1.0) {
            return Err(invalid(
                "net.arch.bn_momentum",
                format!("must be in (0, 1], got {}", self.bn_momentum),
            ));
        }
        Ok(())
    }
}

/// How class weights are derived from label frequencies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeightScheme {
    /// All weights 1.
    None,
    /// `w_c = N / (C · n_c)` over the C classes that take part (balanced weighting).
    Inverse,
    /// `w_c = median(f) / f_c` with `f_c = n_c / N` (Eigen & Fergus 2015).
    MedianFrequency,
}

/// The weighted cross-entropy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossConfig {
    /// Class weighting scheme. Default `median_frequency`.
    pub weighting: WeightScheme,
    /// Exclude cells whose *target* is unknown from the loss (the fusion never changes unknown
    /// cells). Default `true`.
    pub ignore_unknown: bool,
    /// Weights are clipped to this value (rare classes would otherwise dominate). Default 50.
    pub max_class_weight: f32,
    /// Undo the weighting's prior shift at inference [D]: a network trained with class weights
    /// `w` estimates `p(c|x)·w_c` up to normalisation, so the corrector hands the fusion
    /// `softmax(logits − ln w)` — calibrated probabilities — instead of `softmax(logits)`.
    /// Without it, the fusion's confidence test (`c > c_min`) sees rare classes (dynamic)
    /// inflated by their weight. Default `true`.
    pub prior_correction: bool,
    /// τ, how much of the prior shift is undone [D]: the fusion gets `softmax(logits − τ·ln w)`.
    /// `1` gives calibrated probabilities (the arg-max is the most probable state); smaller values
    /// move the decision towards the rare classes (more dynamic cells flipped, at lower
    /// precision); `0` equals `prior_correction = false`. Range `0..=1`. Default 1.
    pub prior_correction_strength: f32,
}

impl Default for LossConfig {
    fn default() -> Self {
        LossConfig {
            weighting: WeightScheme::MedianFrequency,
            ignore_unknown: true,
            max_class_weight: 50.0,
            prior_correction: true,
            prior_correction_strength: 1.0,
        }
    }
}

impl LossConfig {
    /// Range checks.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.max_class_weight.is_finite() && self.max_class_weight > 0.0) {
            return Err(invalid(
                "net.loss.max_class_weight",
                format!("must be positive and finite, got {}", self.max_class_weight),
            ));
        }
        if !(0.0..=1.0).contains(&self.prior_correction_strength) {
            return Err(invalid(
                "net.loss.prior_correction_strength",
                format!("must lie in 0..=1, got {}", self.prior_correction_strength),
            ));
        }
        Ok(())
    }
}

fn invalid(key: &str, message: String) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_owned(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dogm_core::config::ConfigFile;
    use std::path::Path;

    #[test]
    fn defaults_are_valid_and_missing_section_is_default() -> Result<(), ConfigError> {
        let cfg: NetConfig = ConfigFile::parse("", Path::new("x.toml"))?.section("net")?;
        assert_eq!(cfg, NetConfig::default());
        cfg.validate()?;
        assert_eq!(cfg.arch.in_channels(), 16);
        assert_eq!(cfg.arch.side_multiple(), 32);
        assert_eq!(cfg.arch.padded_side(500), 512);
        assert_eq!(cfg.arch.padded_side(125), 128);
        assert_eq!(cfg.arch.padded_side(256), 256);
        Ok(())
    }

    #[test]
    fn nested_tables_parse() -> Result<(), ConfigError> {
        let text = "[net.arch]\nbase_width = 8\nstem = \"none\"\n\
                    [net.loss]\nweighting = \"inverse\"\n";
        let cfg: NetConfig = ConfigFile::parse(text, Path::new("x.toml"))?.section("net")?;
        assert_eq!(cfg.arch.base_width, 8);
        assert_eq!(cfg.arch.stem, Stem::None);
        assert_eq!(cfg.loss.weighting, WeightScheme::Inverse);
        assert_eq!(cfg.arch.width(4), 128);
        Ok(())
    }

    #[test]
    fn unknown_key_and_bad_values_are_named() -> Result<(), ConfigError> {
        let f = ConfigFile::parse("[net.arch]\nwidth = 3\n", Path::new("x.toml"))?;
        let msg = f
            .section::<NetConfig>("net")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(msg.contains("width"), "{msg}");

        let mut cfg = NetConfig::default();
        cfg.arch.dropout = 1.0;
        let msg = cfg
            .validate()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(msg.contains("net.arch.dropout"), "{msg}");

        // The backend and seed are the trainer's: `[net] seed` / `device` (read by nothing in
        // earlier versions) are unknown keys now, not silently ignored.
        for key in ["seed = 7", "device = \"flex\""] {
            let f = ConfigFile::parse(&format!("[net]\n{key}\n"), Path::new("x.toml"))?;
            let msg = f
                .section::<NetConfig>("net")
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            let name = key.split(' ').next().unwrap_or_default();
            assert!(msg.contains(name), "{key}: {msg}");
        }
        Ok(())
    }

    #[test]
    fn width_is_capped() {
        let a = ArchConfig::default();
        let widths: Vec<usize> = (0..=a.depth).map(|l| a.width(l)).collect();
        assert_eq!(widths, vec![32, 64, 128, 256, 256]);
    }
}
