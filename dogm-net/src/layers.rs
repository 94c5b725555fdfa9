//! The network's building blocks, written so that every convolution can run as im2col + gemm.
//!
//! Why not `burn::nn::conv::Conv2d`: burn-flex 0.22.1 implements only the forward convolution;
//! the weight gradient falls back to a generic routine that is 10–16× slower than the forward
//! pass on high-resolution, few-channel layers (`shared/spec/burn.md` §2). These layers keep
//! burn's (and PyTorch's) parameter layout and offer two implementations of the same function
//! ([`ConvImpl`]):
//! - *native*: `burn::tensor::module::conv2d` / `conv_transpose2d`;
//! - *gemm*: im2col by padding + 9 shifted slices, then one (batched) matrix product, so the
//!   backward pass runs through gemm (matmul backward) and slice/pad backward (memory moves).
//!
//! Conventions: tensors are NCHW; a 3×3 weight is `[c_out, c_in, 3, 3]` (= PyTorch `Conv2d`),
//! a 1×1 weight `[c_out, c_in, 1, 1]`, a 2×2 up-convolution weight `[c_in, c_out, 2, 2]`
//! (= PyTorch `ConvTranspose2d`). Space-to-depth / depth-to-space use PyTorch's
//! `pixel_unshuffle` / `pixel_shuffle` channel order (`c·r² + i·r + j`).

use burn::module::{Module, Param};
use burn::nn::{BatchNorm, BatchNormConfig, Initializer};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::module::{conv_transpose2d, conv2d};
use burn::tensor::ops::{ConvOptions, ConvTransposeOptions, PadMode};

use crate::config::ConvImpl;

/// He initialisation (ReLU gain √2, fan-in).
fn he_init() -> Initializer {
    Initializer::KaimingNormal {
        gain: std::f64::consts::SQRT_2,
        fan_out_only: false,
    }
}

/// The implementation to run (`Auto` → `Native`, see [`ConvImpl::Auto`]).
fn resolve(imp: ConvImpl) -> ConvImpl {
    match imp {
        ConvImpl::Auto => ConvImpl::Native,
        other => other,
    }
}

/// Whether `imp` selects the matmul path of a 1×1 or up-convolution (which need no im2col:
/// `Hybrid` and `Gemm` both take it).
fn use_gemm(imp: ConvImpl) -> bool {
    matches!(resolve(imp), ConvImpl::Gemm | ConvImpl::Hybrid)
}

/// A 3×3 convolution, padding 1, stride 1 or 2, optional bias.
#[derive(Module, Debug)]
pub struct Conv3x3 {
    /// `[c_out, c_in, 3, 3]`.
    pub weight: Param<Tensor<4>>,
    /// `[c_out]`.
    pub bias: Option<Param<Tensor<1>>>,
    /// 1 or 2.
    pub stride: usize,
    /// Implementation choice.
    #[module(skip)]
    pub imp: ConvImpl,
}

impl Conv3x3 {
    /// New layer with He-initialised weights (bias zero).
    pub fn new(
        c_in: usize,
        c_out: usize,
        stride: usize,
        bias: bool,
        imp: ConvImpl,
        device: &Device,
    ) -> Self {
        let fan_in = c_in * 9;
        let fan_out = c_out * 9;
        Conv3x3 {
            weight: he_init().init_with([c_out, c_in, 3, 3], Some(fan_in), Some(fan_out), device),
            bias: bias.then(|| {
                Initializer::Zeros.init_with([c_out], Some(fan_in), Some(fan_out), device)
            }),
            stride,
            imp,
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W] → [B, c_out, H/stride, W/stride]` (H, W divisible by the stride).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let bias = self.bias.as_ref().map(|b| b.val());
        let native = |x: Tensor<4>, w: Tensor<4>, bias: Option<Tensor<1>>| {
            conv2d(
                x,
                w,
                bias,
                ConvOptions::new([self.stride; 2], [1, 1], [1, 1], 1),
            )
        };
        match resolve(self.imp) {
            ConvImpl::Gemm => conv3x3_gemm(x, self.weight.val(), bias, self.stride),
            ConvImpl::Hybrid => {
                // Value: exactly the native convolution (the second term is W − W = 0 times
                // finite columns). Gradients: input and bias through the native convolution
                // (its input gradient is a fast transposed convolution), weight through the
                // matmul of the zero term, i.e. `grad_out @ cols(x)ᵀ` in gemm.
                // `detach` keeps `require_grad` in burn, so constants are made with
                // `set_require_grad(false)` (an untracked copy of the node).
                let w = self.weight.val();
                let w_const = w.clone().set_require_grad(false);
                let y = native(x.clone(), w_const.clone(), bias);
                let zero = w - w_const;
                y + conv3x3_gemm(x.set_require_grad(false), zero, None, self.stride)
            }
            _ => native(x, self.weight.val(), bias),
        }
    }
}

/// 3×3 convolution (padding 1) as im2col + matmul.
///
/// `cols[b, c·9 + i·3 + j, p] = x_pad[b, c, s·py + i, s·px + j]`, which is the flattening order of
/// a `[c_out, c_in, 3, 3]` weight, so `out = W.reshape([c_out, 9·c_in]) @ cols`.
pub fn conv3x3_gemm(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    stride: usize,
) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let [c_out, _, _, _] = weight.dims();
    let (ho, wo) = (h / stride, w / stride);
    let xp = x.pad([(1, 1), (1, 1)], PadMode::Constant(0.0));
    let mut taps = Vec::with_capacity(9);
    for i in 0..3 {
        for j in 0..3 {
            let tap = if stride == 1 {
                xp.clone().slice(s![.., .., i..i + ho, j..j + wo])
            } else {
                xp.clone()
                    .slice(s![.., .., i..i + stride * (ho - 1) + 1;stride as isize, j..j + stride * (wo - 1) + 1;stride as isize])
            };
            taps.push(tap);
        }
    }
    let cols: Tensor<5> = Tensor::stack(taps, 2); // [B, C, 9, Ho, Wo]
    let cols = cols.reshape([b, c * 9, ho * wo]);
    let wmat = weight.reshape([1, c_out, c * 9]);
    let out = wmat.matmul(cols).reshape([b, c_out, ho, wo]);
    add_bias(out, bias)
}

fn add_bias(out: Tensor<4>, bias: Option<Tensor<1>>) -> Tensor<4> {
    match bias {
        Some(bias) => {
            let [c] = bias.dims();
            out + bias.reshape([1, c, 1, 1])
        }
        None => out,
    }
}

/// A 1×1 convolution with bias (a per-cell linear map over channels).
#[derive(Module, Debug)]
pub struct Pointwise {
    /// `[c_out, c_in, 1, 1]`.
    pub weight: Param<Tensor<4>>,
    /// `[c_out]`.
    pub bias: Param<Tensor<1>>,
    /// Implementation choice.
    #[module(skip)]
    pub imp: ConvImpl,
}

impl Pointwise {
    /// New layer (He-normal weights with gain `gain_scale·√2`, zero bias).
    pub fn new(c_in: usize, c_out: usize, imp: ConvImpl, device: &Device) -> Self {
        Pointwise {
            weight: he_init().init_with([c_out, c_in, 1, 1], Some(c_in), Some(c_out), device),
            bias: Initializer::Zeros.init_with([c_out], Some(c_in), Some(c_out), device),
            imp,
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W] → [B, c_out, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        if use_gemm(self.imp) {
            let [b, c, h, w] = x.dims();
            let [c_out, _, _, _] = self.weight.dims();
            let out = self
                .weight
                .val()
                .reshape([1, c_out, c])
                .matmul(x.reshape([b, c, h * w]))
                .reshape([b, c_out, h, w]);
            add_bias(out, Some(self.bias.val()))
        } else {
            conv2d(
                x,
                self.weight.val(),
                Some(self.bias.val()),
                ConvOptions::new([1, 1], [0, 0], [1, 1], 1),
            )
        }
    }
}

/// A 2×2 stride-2 transposed convolution with bias (`c_in → c_out`, doubles H and W).
#[derive(Module, Debug)]
pub struct UpConv2x2 {
    /// `[c_in, c_out, 2, 2]` (PyTorch `ConvTranspose2d` layout).
    pub weight: Param<Tensor<4>>,
    /// `[c_out]`.
    pub bias: Param<Tensor<1>>,
    /// Implementation choice.
    #[module(skip)]
    pub imp: ConvImpl,
}

impl UpConv2x2 {
    /// New layer.
    pub fn new(c_in: usize, c_out: usize, imp: ConvImpl, device: &Device) -> Self {
        UpConv2x2 {
            weight: he_init().init_with([c_in, c_out, 2, 2], Some(c_in), Some(c_out * 4), device),
            bias: Initializer::Zeros.init_with([c_out], Some(c_in), Some(c_out), device),
            imp,
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W] → [B, c_out, 2H, 2W]`; `out[b, o, 2y+i, 2x+j] = Σ_c W[c, o, i, j]·x[b, c, y, x] + bias[o]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        if use_gemm(self.imp) {
            let [b, c, h, w] = x.dims();
            let [_, c_out, _, _] = self.weight.dims();
            // [c_in, c_out·4] → [c_out·4, c_in]; rows ordered (o, i, j) = pixel_shuffle order.
            let wmat = self
                .weight
                .val()
                .reshape([c, c_out * 4])
                .transpose()
                .reshape([1, c_out * 4, c]);
            let y = wmat
                .matmul(x.reshape([b, c, h * w]))
                .reshape([b, c_out * 4, h, w]);
            add_bias(depth_to_space(y, 2), Some(self.bias.val()))
        } else {
            conv_transpose2d(
                x,
                self.weight.val(),
                Some(self.bias.val()),
                ConvTransposeOptions::new([2, 2], [0, 0], [0, 0], [1, 1], 1),
            )
        }
    }
}

/// Space-to-depth (PyTorch `pixel_unshuffle(r)`).
///
/// # Shapes
/// `[B, C, H, W] → [B, C·r², H/r, W/r]`, channel `c·r² + i·r + j` holds `x[c, r·y + i, r·x + j]`.
pub fn space_to_depth(x: Tensor<4>, r: usize) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let x: Tensor<6> = x.reshape([b, c, h / r, r, w / r, r]);
    x.permute([0, 1, 3, 5, 2, 4])
        .reshape([b, c * r * r, h / r, w / r])
}

/// Depth-to-space (PyTorch `pixel_shuffle(r)`), the inverse of [`space_to_depth`].
///
/// # Shapes
/// `[B, C·r², H, W] → [B, C, H·r, W·r]`.
pub fn depth_to_space(x: Tensor<4>, r: usize) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let co = c / (r * r);
    let x: Tensor<6> = x.reshape([b, co, r, r, h, w]);
    x.permute([0, 1, 4, 2, 5, 3]).reshape([b, co, h * r, w * r])
}

/// Two (3×3 conv → [BatchNorm] → ReLU) stages.
#[derive(Module, Debug)]
pub struct DoubleConv {
    /// First convolution `c_in → c_out`.
    pub conv1: Conv3x3,
    /// Its BatchNorm (absent with `norm = none`).
    pub bn1: Option<BatchNorm>,
    /// Second convolution `c_out → c_out`.
    pub conv2: Conv3x3,
    /// Its BatchNorm.
    pub bn2: Option<BatchNorm>,
}

impl DoubleConv {
    /// New block; with `batch_norm` the convolutions have no bias.
    pub fn new(
        c_in: usize,
        c_out: usize,
        batch_norm: bool,
        bn_momentum: f64,
        imp: ConvImpl,
        device: &Device,
    ) -> Self {
        let bn = || {
            batch_norm.then(|| {
                BatchNormConfig::new(c_out)
                    .with_momentum(bn_momentum)
                    .init(device)
            })
        };
        DoubleConv {
            conv1: Conv3x3::new(c_in, c_out, 1, !batch_norm, imp, device),
            bn1: bn(),
            conv2: Conv3x3::new(c_out, c_out, 1, !batch_norm, imp, device),
            bn2: bn(),
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W] → [B, c_out, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = self.conv1.forward(x);
        let x = match &self.bn1 {
            Some(bn) => bn.forward(x),
            None => x,
        };
        let x = relu(x);
        let x = self.conv2.forward(x);
        let x = match &self.bn2 {
            Some(bn) => bn.forward(x),
            None => x,
        };
        relu(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    fn max_abs_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
        (a - b).abs().max().into_scalar::<f32>()
    }

    fn random(shape: [usize; 4], device: &Device) -> Tensor<4> {
        Tensor::random(shape, Distribution::Normal(0.0, 1.0), device)
    }

    #[test]
    fn gemm_conv_matches_native_forward_and_gradients() {
        let dev = Device::flex().autodiff();
        dev.seed(1);
        for stride in [1, 2] {
            let x = random([2, 3, 8, 12], &dev).require_grad();
            let w = random([5, 3, 3, 3], &dev).require_grad();
            let bias =
                Tensor::<1>::random([5], Distribution::Normal(0.0, 1.0), &dev).require_grad();
            let a = conv3x3_gemm(x.clone(), w.clone(), Some(bias.clone()), stride);
            let n = conv2d(
                x.clone(),
                w.clone(),
                Some(bias.clone()),
                ConvOptions::new([stride; 2], [1, 1], [1, 1], 1),
            );
            assert_eq!(a.dims(), n.dims());
            assert!(max_abs_diff(a.clone(), n.clone()) < 1e-4, "stride {stride}");
            // Gradients of a fixed random projection of the output.
            let proj = random(a.dims(), &dev);
            let ga = (a * proj.clone()).sum().backward();
            let gn = (n * proj).sum().backward();
            let (gwa, gwn) = (w.grad(&ga), w.grad(&gn));
            let (gxa, gxn) = (x.grad(&ga), x.grad(&gn));
            match (gwa, gwn, gxa, gxn) {
                (Some(gwa), Some(gwn), Some(gxa), Some(gxn)) => {
                    assert!(max_abs_diff(gwa, gwn) < 1e-3);
                    assert!(max_abs_diff(gxa, gxn) < 1e-3);
                }
                _ => panic!("missing gradient (stride {stride})"),
            }
        }
    }

    #[test]
    fn every_conv3x3_implementation_gives_the_same_values_and_gradients() {
        let dev = Device::flex().autodiff();
        dev.seed(7);
        let x = random([2, 4, 6, 10], &dev);
        let proj = random([2, 3, 3, 5], &dev);
        let mut reference: Option<(Tensor<4>, Tensor<4>, Tensor<4>)> = None;
        // One set of weights for every implementation (the device RNG is process-global and
        // other tests draw from it concurrently, so re-seeding per layer is not enough).
        let base = Conv3x3::new(4, 3, 2, true, ConvImpl::Native, &dev);
        for imp in [
            ConvImpl::Native,
            ConvImpl::Gemm,
            ConvImpl::Hybrid,
            ConvImpl::Auto,
        ] {
            let mut conv = base.clone();
            conv.imp = imp;
            let xg = x.clone().require_grad();
            let y = conv.forward(xg.clone());
            let g = (y.clone() * proj.clone()).sum().backward();
            let (Some(gw), Some(gx)) = (conv.weight.val().grad(&g), xg.grad(&g)) else {
                panic!("missing gradient for {imp:?}")
            };
            match &reference {
                None => reference = Some((y.detach(), gw, gx)),
                Some((y0, gw0, gx0)) => {
                    assert!(max_abs_diff(y.detach(), y0.clone()) < 1e-4, "{imp:?} value");
                    assert!(max_abs_diff(gw, gw0.clone()) < 1e-3, "{imp:?} weight grad");
                    assert!(max_abs_diff(gx, gx0.clone()) < 1e-3, "{imp:?} input grad");
                }
            }
        }
    }

    #[test]
    fn pointwise_and_upconv_paths_agree() {
        let dev = Device::flex();
        dev.seed(2);
        let x = random([2, 6, 5, 7], &dev);
        let mut p = Pointwise::new(6, 4, ConvImpl::Native, &dev);
        let a = p.forward(x.clone());
        p.imp = ConvImpl::Gemm;
        let b = p.forward(x.clone());
        assert_eq!(a.dims(), [2, 4, 5, 7]);
        assert!(max_abs_diff(a, b) < 1e-5);

        let mut u = UpConv2x2::new(6, 3, ConvImpl::Native, &dev);
        u.bias = Param::from_tensor(Tensor::<1>::random(
            [3],
            Distribution::Normal(0.0, 1.0),
            &dev,
        ));
        let a = u.forward(x.clone());
        u.imp = ConvImpl::Gemm;
        let b = u.forward(x);
        assert_eq!(a.dims(), [2, 3, 10, 14]);
        assert!(max_abs_diff(a, b) < 1e-5);
    }

    #[test]
    fn space_to_depth_roundtrip_and_order() {
        let dev = Device::flex();
        // x[0, 0, y, x] = 10·y + x on a 4×4 grid.
        let vals: Vec<f32> = (0..16).map(|i| (10 * (i / 4) + i % 4) as f32).collect();
        let x = Tensor::<4>::from_data(TensorData::new(vals.clone(), [1, 1, 4, 4]), &dev);
        let s = space_to_depth(x.clone(), 2);
        assert_eq!(s.dims(), [1, 4, 2, 2]);
        // Channel i·2 + j at (y, x) holds x[2y + i, 2x + j] (pixel_unshuffle order).
        let d = s
            .clone()
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap_or_default();
        assert_eq!(&d[0..4], &[0.0, 2.0, 20.0, 22.0]); // channel 0: (i, j) = (0, 0)
        assert_eq!(&d[4..8], &[1.0, 3.0, 21.0, 23.0]); // channel 1: (0, 1)
        assert_eq!(&d[8..12], &[10.0, 12.0, 30.0, 32.0]); // channel 2: (1, 0)
        let back = depth_to_space(s, 2)
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap_or_default();
        assert_eq!(back, vals);
    }
}
