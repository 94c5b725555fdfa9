//! The encoder-decoder (U-Net family) that corrects DOGMap cell states (paper §III-B.1, Fig. 1).
//!
//! Architecture ([`ArchConfig`], defaults in brackets):
//! 1. zero-pad the `4K × side × side` stack bottom/right to a multiple of
//!    `stem factor · 2^depth` [2·16 = 32: 500 → 512, 125 → 128, 256 → 256];
//! 2. stem [space_to_depth]: `pixel_unshuffle(2)` (`4K → 16K` channels at half resolution), or a
//!    3×3 stride-2 convolution, or none (first level at full resolution);
//! 3. encoder: `depth` levels of [`DoubleConv`] (3×3 conv → BatchNorm → ReLU, twice) with widths
//!    `base_width · 2^l` (capped at `max_width`) [32, 64, 128, 256], each followed by a 2×2
//!    max-pool; bottleneck [`DoubleConv`] [256] with dropout;
//! 4. decoder: per level a 2×2 stride-2 up-convolution, concatenation with the encoder's skip,
//!    and a [`DoubleConv`];
//! 5. head: 1×1 convolution to `4·r²` channels and `pixel_shuffle(r)` back to full resolution
//!    (r = stem factor), plus a full-resolution 1×1 "identity" path from the current map
//!    (channels 0..4) so the net can copy the conventional state where it needs no correction;
//! 6. crop back to `side × side`.
//!
//! Why the stem: every full-resolution, few-channel convolution is expensive to train on flex
//! (its conv weight gradient is a slow fallback); with the stem no 3×3 convolution runs at full
//! resolution. The measured trade-offs are in the crate docs (README section of `lib.rs`).

use burn::module::{Module, Param};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, Dropout, DropoutConfig};
use burn::prelude::*;
use burn::tensor::ops::PadMode;

use crate::config::{ArchConfig, ConvImpl, Norm, Stem};
use crate::error::NetError;
use crate::layers::{Conv3x3, DoubleConv, Pointwise, UpConv2x2, depth_to_space, space_to_depth};

/// One decoder level: up-convolution, concatenation with the skip, double convolution.
#[derive(Module, Debug)]
pub struct DecoderLevel {
    /// `width(l+1) → width(l)`, doubles the resolution.
    pub up: UpConv2x2,
    /// `2·width(l) → width(l)`.
    pub conv: DoubleConv,
}

/// The state-correction network. Field names are the tensor names of the safetensors export
/// (see [`crate::checkpoint`]).
#[derive(Module, Debug)]
pub struct DogmUNet {
    /// Strided-conv stem (only with `stem = strided_conv`).
    pub stem: Option<Conv3x3>,
    /// Its BatchNorm (with `norm = batch`).
    pub stem_bn: Option<BatchNorm>,
    /// Encoder levels `0..depth`.
    pub enc: Vec<DoubleConv>,
    /// Bottleneck at level `depth`.
    pub bottleneck: DoubleConv,
    /// Decoder levels, index `l` produces level `l` (applied from `depth−1` down to 0).
    pub dec: Vec<DecoderLevel>,
    /// `width(0) → 4·r²`.
    pub head: Pointwise,
    /// Full-resolution `4 → 4` path from the current map.
    pub identity: Pointwise,
    /// 2×2 max-pool.
    pub pool: MaxPool2d,
    /// Bottleneck dropout (active only while training on an autodiff device).
    pub dropout: Dropout,
    /// The architecture this network was built from.
    #[module(skip)]
    pub arch: ArchConfig,
}

impl DogmUNet {
    /// Builds a freshly initialised network on `device` (seed the device first for
    /// reproducible weights). The config must be valid ([`ArchConfig::validate`]).
    pub fn new(arch: &ArchConfig, device: &Device) -> Result<Self, NetError> {
        arch.validate()?;
        let bn = arch.norm == Norm::Batch;
        let imp = arch.conv_impl;
        let r = arch.stem.factor();
        let (stem, stem_bn, first_in) = match arch.stem {
            Stem::None => (None, None, arch.in_channels()),
            Stem::SpaceToDepth => (None, None, arch.in_channels() * r * r),
            Stem::StridedConv => (
                Some(Conv3x3::new(
                    arch.in_channels(),
                    arch.width(0),
                    2,
                    !bn,
                    imp,
                    device,
                )),
                bn.then(|| {
                    burn::nn::BatchNormConfig::new(arch.width(0))
                        .with_momentum(arch.bn_momentum)
                        .init(device)
                }),
                arch.width(0),
            ),
        };
        let mut enc = Vec::with_capacity(arch.depth);
        let mut c_in = first_in;
        for l in 0..arch.depth {
            enc.push(DoubleConv::new(
                c_in,
                arch.width(l),
                bn,
                arch.bn_momentum,
                imp,
                device,
            ));
            c_in = arch.width(l);
        }
        let bottleneck = DoubleConv::new(
            c_in,
            arch.width(arch.depth),
            bn,
            arch.bn_momentum,
            imp,
            device,
        );
        let dec = (0..arch.depth)
            .map(|l| DecoderLevel {
                up: UpConv2x2::new(arch.width(l + 1), arch.width(l), imp, device),
                conv: DoubleConv::new(
                    2 * arch.width(l),
                    arch.width(l),
                    bn,
                    arch.bn_momentum,
                    imp,
                    device,
                ),
            })
            .collect();
        Ok(DogmUNet {
            stem,
            stem_bn,
            enc,
            bottleneck,
            dec,
            head: Pointwise::new(
                arch.width(0),
                dogm_core::grid::NUM_STATES * r * r,
                imp,
                device,
            ),
            identity: Pointwise::new(
                dogm_core::grid::NUM_STATES,
                dogm_core::grid::NUM_STATES,
                imp,
                device,
            ),
            pool: MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init(),
            dropout: DropoutConfig::new(arch.dropout).init(),
            arch: arch.clone(),
        })
    }

    /// Switches the convolution implementation of every layer (same function, other speed).
    pub fn with_conv_impl(self, imp: ConvImpl) -> Self {
        let mut m = self;
        m.arch.conv_impl = imp;
        let set3 = |c: &mut Conv3x3| c.imp = imp;
        let set_dc = |d: &mut DoubleConv| {
            d.conv1.imp = imp;
            d.conv2.imp = imp;
        };
        if let Some(s) = m.stem.as_mut() {
            set3(s);
        }
        m.enc.iter_mut().for_each(set_dc);
        set_dc(&mut m.bottleneck);
        for d in m.dec.iter_mut() {
            d.up.imp = imp;
            set_dc(&mut d.conv);
        }
        m.head.imp = imp;
        m.identity.imp = imp;
        m
    }

    /// Folds every BatchNorm into the convolution before it, for inference: with BN's running
    /// statistics, `bn(conv(x)) = γ·(W∗x + b − μ)/√(σ² + ε) + β` is itself a convolution with
    /// weight `W·γ/√(σ² + ε)` (per output channel) and bias `(b − μ)·γ/√(σ² + ε) + β`.
    ///
    /// The result is exactly the `norm = none` architecture (convolutions with bias, no
    /// BatchNorm), and `arch.norm` says so: it computes the same function as the inference
    /// model it came from (up to float rounding; tested), and a checkpoint saved from it is a
    /// valid `norm = none` checkpoint. Call it on an inference model ([`Module::valid`]);
    /// training the folded model trains a network without normalisation. A model without
    /// BatchNorm is returned unchanged.
    pub fn fold_batch_norm(self) -> Self {
        let mut m = self;
        // Both `take`s run before the match: a stem without BatchNorm (`norm = none`, or a model
        // folded before) must be put back, not dropped.
        m.stem = match (m.stem.take(), m.stem_bn.take()) {
            (Some(conv), Some(bn)) => Some(fold_conv_bn(conv, &bn)),
            (stem, _) => stem,
        };
        let fold_dc = |d: DoubleConv| -> DoubleConv {
            let DoubleConv {
                conv1,
                bn1,
                conv2,
                bn2,
            } = d;
            DoubleConv {
                conv1: match &bn1 {
                    Some(bn) => fold_conv_bn(conv1, bn),
                    None => conv1,
                },
                bn1: None,
                conv2: match &bn2 {
                    Some(bn) => fold_conv_bn(conv2, bn),
                    None => conv2,
                },
                bn2: None,
            }
        };
        m.enc = std::mem::take(&mut m.enc)
            .into_iter()
            .map(fold_dc)
            .collect();
        m.bottleneck = fold_dc(m.bottleneck);
        m.dec = std::mem::take(&mut m.dec)
            .into_iter()
            .map(|d| DecoderLevel {
                up: d.up,
                conv: fold_dc(d.conv),
            })
            .collect();
        m.arch.norm = Norm::None;
        m
    }

    /// Class logits for a batch of stacks of any side.
    ///
    /// # Shapes
    /// - `x`: `[B, 4·K, H, W]` f32, channel-major DOGMap stack: map `k` (0 = current, 1 = the
    ///   previous cycle, …) in channels `4k..4k+4`, ordered unknown, free, static, dynamic;
    ///   `H` = rows = `iy`, `W` = columns = `ix` (dogm-core's `[state][iy][ix]` layout, batched).
    /// - returns: `[B, 4, H, W]` unnormalised logits in the same class order and cell layout.
    ///
    /// `H` and `W` need not be multiples of `stem factor · 2^depth`: the input is zero-padded at
    /// the bottom/right and the output cropped back.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [_, _, h, w] = x.dims();
        let m = self.arch.side_multiple();
        let (hp, wp) = (h.div_ceil(m) * m, w.div_ceil(m) * m);
        let x = if (hp, wp) != (h, w) {
            x.pad([(0, hp - h), (0, wp - w)], PadMode::Constant(0.0))
        } else {
            x
        };
        let y = self.forward_padded(x);
        if (hp, wp) != (h, w) {
            y.slice(s![.., .., 0..h, 0..w])
        } else {
            y
        }
    }

    /// [`Self::forward`] on an input whose sides are already multiples of the side multiple.
    fn forward_padded(&self, x: Tensor<4>) -> Tensor<4> {
        let r = self.arch.stem.factor();
        let current = x
            .clone()
            .slice(s![.., 0..dogm_core::grid::NUM_STATES, .., ..]);
        let mut h = match (&self.stem, self.arch.stem) {
            (Some(conv), _) => {
                let y = conv.forward(x);
                let y = match &self.stem_bn {
                    Some(bn) => bn.forward(y),
                    None => y,
                };
                burn::tensor::activation::relu(y)
            }
            (None, Stem::SpaceToDepth) => space_to_depth(x, r),
            (None, _) => x,
        };
        let mut skips = Vec::with_capacity(self.enc.len());
        for level in &self.enc {
            let y = level.forward(h);
            skips.push(y.clone());
            h = self.pool.forward(y);
        }
        h = self.dropout.forward(self.bottleneck.forward(h));
        for (level, skip) in self.dec.iter().zip(skips).rev() {
            let up = level.up.forward(h);
            h = level.conv.forward(Tensor::cat(vec![up, skip], 1));
        }
        let logits = self.head.forward(h);
        let logits = if r > 1 {
            depth_to_space(logits, r)
        } else {
            logits
        };
        logits + self.identity.forward(current)
    }

    /// Number of trainable parameters (BatchNorm running statistics excluded, as in PyTorch).
    pub fn num_trainable_params(&self) -> usize {
        let bn_stats: usize = self
            .batch_norms()
            .iter()
            .map(|bn| 2 * bn.gamma.dims()[0])
            .sum();
        self.num_params() - bn_stats
    }

    fn batch_norms(&self) -> Vec<&BatchNorm> {
        let mut out: Vec<&BatchNorm> = Vec::new();
        out.extend(self.stem_bn.iter());
        for d in self
            .enc
            .iter()
            .chain(std::iter::once(&self.bottleneck))
            .chain(self.dec.iter().map(|d| &d.conv))
        {
            out.extend(d.bn1.iter());
            out.extend(d.bn2.iter());
        }
        out
    }

    /// Forward pass from host buffers: `stacks` is `b` stacks of `4K × side × side` f32
    /// (channel-major, concatenated); returns `b × 4 × side × side` logits.
    pub fn logits_host(
        &self,
        stacks: &[f32],
        b: usize,
        side: usize,
        device: &Device,
    ) -> Result<Vec<f32>, NetError> {
        let x = stacks_to_tensor(stacks, b, self.arch.in_channels(), side, device)?;
        tensor_to_vec(self.forward(x), "logits")
    }
}

/// `bn(conv(x))` (BatchNorm with its running statistics) as one convolution with bias.
fn fold_conv_bn(conv: Conv3x3, bn: &BatchNorm) -> Conv3x3 {
    let [c_out, _, _, _] = conv.weight.dims();
    let scale = bn.gamma.val() / bn.running_var.value().add_scalar(bn.epsilon).sqrt();
    let shift = match &conv.bias {
        Some(b) => b.val() - bn.running_mean.value(),
        None => bn.running_mean.value().neg(),
    };
    let bias = shift * scale.clone() + bn.beta.val();
    let weight = conv.weight.val() * scale.reshape([c_out, 1, 1, 1]);
    Conv3x3 {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(bias)),
        stride: conv.stride,
        imp: conv.imp,
    }
}

/// Uploads `b` channel-major stacks of `c × side × side` f32 as a `[b, c, side, side]` tensor.
pub fn stacks_to_tensor(
    data: &[f32],
    b: usize,
    c: usize,
    side: usize,
    device: &Device,
) -> Result<Tensor<4>, NetError> {
    let expected = b * c * side * side;
    if data.len() != expected || b == 0 || side == 0 {
        return Err(NetError::Shape {
            what: "input stacks".into(),
            expected: format!("{b} × {c} × {side} × {side} = {expected} f32 (b, side > 0)"),
            found: format!("{} f32", data.len()),
        });
    }
    Ok(Tensor::from_data(
        TensorData::new(data.to_vec(), [b, c, side, side]),
        device,
    ))
}

/// Reads a float tensor back to the host (row-major).
pub fn tensor_to_vec<const D: usize>(t: Tensor<D>, what: &str) -> Result<Vec<f32>, NetError> {
    let data = t.try_into_data().map_err(|e| NetError::Readback {
        what: what.into(),
        message: format!("{e:?}"),
    })?;
    data.try_into_vec_as::<f32>()
        .map_err(|e| NetError::Readback {
            what: what.into(),
            message: format!("{e:?}"),
        })
}
