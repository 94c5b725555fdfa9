//! `net-probe`: writes a small, briefly trained dogm-net checkpoint plus a probe input and the
//! logits burn computes for it, so that the Python side can be checked end to end:
//!
//! ```text
//! cargo run -p dogm-net --bin net-probe -- --out /tmp/probe
//! .venv/bin/python tools/check_safetensors.py /tmp/probe/ckpt
//! .venv/bin/python tools/peer_unet_torch.py load /tmp/probe/ckpt --probe /tmp/probe
//! ```
//!
//! Output: `OUT/ckpt/` (checkpoint directory), `OUT/probe_input.npy` (`[1, 4K, S, S]` f32) and
//! `OUT/probe_logits.npy` (`[1, 4, S, S]` f32, inference mode).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use burn::prelude::*;
use clap::Parser;
use dogm_core::grid::GridSpec;
use dogm_net::{
    ArchConfig, Batch, CheckpointMetadata, ClassWeights, DeviceChoice, Norm, Stem, TrainState,
};
use npyz::WriterBuilder;

#[derive(Parser, Debug)]
#[command(about = "Write a probe checkpoint and its logits for the Python checks")]
struct Args {
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Grid side in cells (odd sides exercise the padding).
    #[arg(long, default_value_t = 50)]
    side: usize,
    /// Base width of the network.
    #[arg(long, default_value_t = 8)]
    base_width: usize,
    /// Down-sampling steps.
    #[arg(long, default_value_t = 3)]
    depth: usize,
    /// Stem: none | space_to_depth | strided_conv.
    #[arg(long, default_value = "space_to_depth")]
    stem: String,
    /// Normalisation: batch | none.
    #[arg(long, default_value = "batch")]
    norm: String,
    /// Training steps before saving (BatchNorm statistics and weights move away from init).
    #[arg(long, default_value_t = 3)]
    steps: usize,
    /// Backend: flex | ndarray | wgpu.
    #[arg(long, default_value = "flex")]
    device: String,
}

fn parse_enum<T: serde::de::DeserializeOwned>(s: &str, what: &str) -> Result<T> {
    serde_json::from_value(serde_json::Value::String(s.to_owned()))
        .with_context(|| format!("--{what} `{s}`"))
}

fn write_npy(path: &Path, shape: &[u64], data: &[f32]) -> Result<()> {
    let mut buf = Vec::new();
    {
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut buf)
            .begin_nd()
            .with_context(|| format!("npy header for {}", path.display()))?;
        w.extend(data.iter().copied())
            .with_context(|| format!("npy data for {}", path.display()))?;
        w.finish()
            .with_context(|| format!("npy finish for {}", path.display()))?;
    }
    dogm_core::io::write_atomic(path, &buf).with_context(|| format!("writing {}", path.display()))
}

fn main() -> Result<()> {
    let args = Args::parse();
    let stem: Stem = parse_enum(&args.stem, "stem")?;
    let norm: Norm = parse_enum(&args.norm, "norm")?;
    let device: DeviceChoice = args.device.parse().context("--device")?;
    let arch = ArchConfig {
        base_width: args.base_width,
        depth: args.depth,
        stem,
        norm,
        ..ArchConfig::default()
    };
    arch.validate().context("network options")?;
    let side = args.side;
    let grid = GridSpec::new(side as f32 * 0.2, 0.2).context("grid")?;
    let c = arch.in_channels();
    let input: Vec<f32> = (0..c * side * side)
        .map(|i| ((i * 37 % 101) as f32) / 101.0)
        .collect();
    let targets: Vec<u8> = (0..side * side)
        .map(|i| ((i * 5 + i / side) % 13 % 4) as u8)
        .collect();

    let dev = device.device()?;
    let mut st = TrainState::new(&arch, ClassWeights::uniform(true), &dev, 7)?;
    let batch = Batch::new(input.clone(), targets, 1, c, side)?;
    for _ in 0..args.steps {
        st.step(&batch, 1e-2)?;
    }
    let ckpt = args.out.join("ckpt");
    let meta = CheckpointMetadata {
        dataset: "net-probe synthetic input".into(),
        steps: st.steps,
        class_weights: Some(st.weights.clone()),
        ..CheckpointMetadata::default()
    };
    dogm_net::save_checkpoint(&ckpt, &st.model, &grid, &meta, None)
        .with_context(|| format!("saving {}", ckpt.display()))?;
    let logits =
        st.inference_model()
            .logits_host(&input, 1, side, &dev.clone().without_autodiff())?;
    let s = side as u64;
    write_npy(
        &args.out.join("probe_input.npy"),
        &[1, c as u64, s, s],
        &input,
    )?;
    write_npy(&args.out.join("probe_logits.npy"), &[1, 4, s, s], &logits)?;
    let n = Tensor::<1>::from_floats(logits.as_slice(), &Device::flex())
        .abs()
        .max()
        .into_scalar::<f32>();
    println!(
        "wrote {} (arch {:?}), probe {side}×{side}, max |logit| {n:.4}",
        ckpt.display(),
        arch
    );
    Ok(())
}
