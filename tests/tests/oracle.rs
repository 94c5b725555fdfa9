//! The hybrid's ceiling: with an oracle corrector (the labeler's ground truth at every cycle) the
//! Table I fusion must improve the dynamic cells over the baseline DOGM on the same scenes — more
//! dynamic IoU and precision — while leaving every cell the baseline never observed unknown.
//! If this fails, no network can make the hybrid better than the baseline (see
//! `evaluator::oracle`).

use std::path::Path;

use dogm_core::config::ConfigFile;
use dogm_core::dataset::NuScenes;
use evaluator::EvalSetup;
use evaluator::oracle::OracleCorrector;
use evaluator::runner::{RunSettings, evaluate_dataset};
use labeler::Labeler;
use trainer::run::RunSetup;

#[test]
fn oracle_corrector_improves_dynamic_cells_through_the_fusion() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let root = tmp.path().join("data");
    let synth = e2e_tests::tiny_dataset(&root).expect("tiny synthetic dataset");
    let version = synth.version();
    let text = e2e_tests::ci_config_text(
        &root,
        &version,
        &tmp.path().join("run"),
        &[("labeler", "dynamic_outside_boxes", "static".into())],
    )
    .expect("config");
    let file = ConfigFile::parse(&text, Path::new("oracle.toml")).expect("config parses");
    let setup = RunSetup::from_file(file).expect("config is valid");
    let db = NuScenes::load(&root, &version).expect("dataset loads");
    let eval_setup = EvalSetup {
        grid: setup.grid,
        eval: setup.eval.clone(),
        labeler: setup.labeler.clone(),
        config_text: text.clone(),
        dataset: version.clone(),
    };
    let mut oracle = OracleCorrector::new(
        &db,
        Labeler::new(setup.labeler.clone()).expect("labeler config"),
    );
    let cycle_cfg = setup.dataset.cycle_config();
    // Every scene of the tiny set: five 3-s scenes, 30 keyframes.
    let names: Vec<String> = (0..5).map(|i| format!("synth-{i:04}")).collect();
    let results = evaluate_dataset(
        &db,
        &names,
        &eval_setup,
        RunSettings {
            cycle_cfg: &cycle_cfg,
            params: &setup.params,
            seed: setup.dogm.seed,
        },
        Some(&mut oracle),
        |_, _| {},
    )
    .expect("evaluation");
    let [baseline, hybrid] = &results.methods[..] else {
        panic!(
            "expected baseline and hybrid, got {}",
            results.methods.len()
        );
    };
    let (b, h) = (&baseline.grid, &hybrid.grid);
    let get = |v: Option<f64>, what: &str| v.unwrap_or_else(|| panic!("{what} undefined"));
    let (b_iou, h_iou) = (
        get(b.iou.dynamic, "baseline dynamic IoU"),
        get(h.iou.dynamic, "oracle dynamic IoU"),
    );
    let (b_p, h_p) = (
        get(b.precision.dynamic, "baseline dynamic precision"),
        get(h.precision.dynamic, "oracle dynamic precision"),
    );
    eprintln!(
        "dynamic IoU {b_iou:.3} -> {h_iou:.3}, dynamic precision {b_p:.3} -> {h_p:.3} ({} keyframes)",
        results.keyframes
    );
    assert!(
        h_iou > b_iou + 0.02,
        "oracle dynamic IoU {h_iou:.3} vs baseline {b_iou:.3}"
    );
    assert!(
        h_p > b_p,
        "oracle dynamic precision {h_p:.3} vs baseline {b_p:.3}"
    );
    // Occupancy is only added inside boxes and never removed: ground-truth free space stays
    // free (its recall must not drop beyond noise).
    let (b_rf, h_rf) = (
        get(b.recall.free, "baseline free recall"),
        get(h.recall.free, "oracle free recall"),
    );
    assert!(
        h_rf > b_rf - 0.01,
        "free recall {h_rf:.3} vs baseline {b_rf:.3}"
    );
}
