//! NetCorrector behind dogm-core's Corrector trait: probabilities in the contract's layout,
//! grid checks, and agreement with the network's own softmax.

use burn::prelude::*;
use burn::tensor::activation::softmax;
use dogm_core::corrector::Corrector;
use dogm_core::grid::GridSpec;
use dogm_net::model::stacks_to_tensor;
use dogm_net::{ArchConfig, DogmUNet, NetCorrector};

type TestResult = Result<(), Box<dyn std::error::Error>>;

fn setup(side: usize) -> Result<(NetCorrector, GridSpec, Vec<f32>), Box<dyn std::error::Error>> {
    let arch = ArchConfig {
        base_width: 4,
        depth: 2,
        ..ArchConfig::default()
    };
    let dev = Device::flex();
    dev.seed(8);
    let model = DogmUNet::new(&arch, &dev)?;
    let grid = GridSpec::new(side as f32 * 0.4, 0.4)?;
    let stack: Vec<f32> = (0..16 * side * side)
        .map(|i| ((i * 13 % 29) as f32) / 29.0)
        .collect();
    Ok((NetCorrector::new(model, grid, dev), grid, stack))
}

#[test]
fn probabilities_follow_the_contract() -> TestResult {
    let side = 25; // odd: padded inside the network
    let (mut corr, grid, stack) = setup(side)?;
    assert_eq!(corr.history_len(), 4);
    let mut probs = vec![f32::NAN; 4 * side * side];
    corr.correct(&grid, &stack, &mut probs)?;
    let n = side * side;
    for cell in 0..n {
        let p: Vec<f32> = (0..4).map(|k| probs[k * n + cell]).collect();
        assert!(
            p.iter().all(|v| (0.0..=1.0).contains(v)),
            "cell {cell}: {p:?}"
        );
        assert!(
            (p.iter().sum::<f32>() - 1.0).abs() < 1e-5,
            "cell {cell}: {p:?}"
        );
    }
    // Same as softmax over the network's logits, channel-major.
    let dev = Device::flex();
    let x = stacks_to_tensor(&stack, 1, 16, side, &dev)?;
    let expect = dogm_net::model::tensor_to_vec(softmax(corr.model().forward(x), 1), "p")?;
    let max = expect
        .iter()
        .zip(&probs)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(max < 1e-6, "{max}");
    Ok(())
}

#[test]
fn wrong_grid_or_buffers_are_errors() -> TestResult {
    let side = 16;
    let (mut corr, grid, stack) = setup(side)?;
    let other = GridSpec::new(8.0, 0.4)?; // 20 cells
    let mut probs = vec![0.0; 4 * side * side];
    let err = corr
        .correct(&other, &stack, &mut probs)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(err.contains("grid mismatch"), "{err}");
    let err = corr
        .correct(&grid, &stack[1..], &mut probs)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(err.contains("input stacks"), "{err}");
    let mut short = vec![0.0; 7];
    assert!(corr.correct(&grid, &stack, &mut short).is_err());
    Ok(())
}

#[test]
fn prior_correction_divides_by_the_class_weights() -> TestResult {
    // softmax(z − ln w) ∝ softmax(z) / w: the corrected probabilities are the plain ones divided
    // by the class weight and renormalised per cell (weight 0 = not corrected).
    let side = 9;
    let (plain, grid, stack) = setup(side)?;
    let weights = dogm_net::ClassWeights {
        weights: [0.0, 0.5, 1.0, 8.0],
        scheme: dogm_net::WeightScheme::MedianFrequency,
        ignore_unknown: true,
        counts: dogm_net::LabelCounts::default(),
    };
    let mut corrected = NetCorrector::new(plain.model().clone(), grid, Device::flex())
        .with_prior_correction(&weights);
    assert!(corrected.prior_correction().is_some());
    let mut plain = plain;
    let (mut p, mut q) = (vec![0.0; 4 * side * side], vec![0.0; 4 * side * side]);
    plain.correct(&grid, &stack, &mut p)?;
    corrected.correct(&grid, &stack, &mut q)?;
    let n = side * side;
    let divide = [1.0, 0.5, 1.0, 8.0];
    for cell in 0..n {
        let raw: Vec<f32> = (0..4).map(|k| p[k * n + cell] / divide[k]).collect();
        let sum: f32 = raw.iter().sum();
        for k in 0..4 {
            let want = raw[k] / sum;
            let got = q[k * n + cell];
            assert!(
                (want - got).abs() < 1e-5,
                "cell {cell} class {k}: {got} vs {want}"
            );
        }
    }
    let back = corrected.without_prior_correction();
    assert!(back.prior_correction().is_none());
    Ok(())
}

#[test]
fn loss_config_scales_or_removes_the_prior_correction() -> TestResult {
    // τ scales the offsets ln w; prior_correction = false removes them; weight 0 stays 0.
    let (plain, grid, _) = setup(5)?;
    let weights = dogm_net::ClassWeights {
        weights: [0.0, 0.5, 1.0, 8.0],
        scheme: dogm_net::WeightScheme::MedianFrequency,
        ignore_unknown: true,
        counts: dogm_net::LabelCounts::default(),
    };
    let full = NetCorrector::new(plain.model().clone(), grid, Device::flex())
        .with_prior_correction(&weights);
    let half = dogm_net::LossConfig {
        prior_correction_strength: 0.5,
        ..dogm_net::LossConfig::default()
    };
    // Applying the config twice sets τ, it does not compound it.
    let offsets = full
        .with_loss_config(&half)
        .with_loss_config(&half)
        .prior_correction()
        .ok_or("offsets kept")?;
    let want = [0.0, 0.5f32.ln() / 2.0, 0.0, 8.0f32.ln() / 2.0];
    for k in 0..4 {
        assert!(
            (offsets[k] - want[k]).abs() < 1e-6,
            "{offsets:?} vs {want:?}"
        );
    }
    let off = dogm_net::LossConfig {
        prior_correction: false,
        ..dogm_net::LossConfig::default()
    };
    let none = NetCorrector::new(plain.model().clone(), grid, Device::flex())
        .with_prior_correction(&weights)
        .with_loss_config(&off);
    assert!(none.prior_correction().is_none());
    // The default (τ = 1) keeps the full correction.
    let kept = NetCorrector::new(plain.model().clone(), grid, Device::flex())
        .with_prior_correction(&weights)
        .with_loss_config(&dogm_net::LossConfig::default())
        .prior_correction()
        .ok_or("offsets kept")?;
    assert!((kept[3] - 8.0f32.ln()).abs() < 1e-6);
    let bad = dogm_net::LossConfig {
        prior_correction_strength: 1.5,
        ..dogm_net::LossConfig::default()
    };
    assert!(
        bad.validate()
            .is_err_and(|e| e.to_string().contains("prior_correction_strength"))
    );
    Ok(())
}
