//! The hybrid's ceiling: with an oracle corrector (the labeler's ground truth at every cycle) the
//! Table I fusion must improve the dynamic cells over the baseline DOGM on the same scenes — more
//! dynamic IoU and precision — while leaving every cell the baseline never observed unknown.
//! If this fails, no network can make the hybrid better than the baseline (see
//! `evaluator::oracle`). The split of that ceiling by the DOGM's state (`OracleCells`) must be a
//! true split: an oracle that answers no cell is the baseline, bit for bit, and one that answers
//! only the DOGM's dynamic cells can only flip them to static (Table I's D → S).

use dogm_core::grid::CellState;
use evaluator::oracle::{OracleCells, OracleCorrector};
use evaluator::runner::evaluate_dataset;
use labeler::Labeler;

#[test]
fn oracle_corrector_improves_dynamic_cells_through_the_fusion() {
    let results = oracle_run(OracleCells::ALL);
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

/// Baseline and hybrid results of an oracle restricted to `cells`, on every scene of the tiny set
/// (five 3-s scenes, 30 keyframes).
fn oracle_run(cells: OracleCells) -> evaluator::Results {
    let tmp = tempfile::tempdir().expect("tempdir");
    let f = e2e_tests::eval_fixture(
        tmp.path(),
        &[("labeler", "dynamic_outside_boxes", "static".into())],
    )
    .expect("tiny dataset and config");
    let mut oracle = OracleCorrector::new(
        &f.db,
        Labeler::new(f.setup.labeler.clone()).expect("labeler config"),
    )
    .with_cells(cells);
    evaluate_dataset(
        &f.db,
        &f.names,
        &f.eval,
        f.run_settings(),
        Some(&mut oracle),
        |_, _| {},
    )
    .expect("evaluation")
}

#[test]
fn oracle_answering_no_cell_is_the_baseline() {
    let results = oracle_run(OracleCells::only(&[]));
    let [baseline, hybrid] = &results.methods[..] else {
        panic!("expected baseline and hybrid");
    };
    assert!(baseline.confusion.frames > 0);
    // "Unknown, confidence 1" everywhere: Table I keeps every state, nothing turns dynamic, so
    // the closed loop (particle births included) runs exactly as without a corrector.
    assert_eq!(hybrid.confusion, baseline.confusion);
    assert_eq!(hybrid.detection, baseline.detection);
}

#[test]
fn oracle_on_dynamic_cells_only_flips_dynamic_to_static() {
    let results = oracle_run(OracleCells::only(&[CellState::Dynamic]));
    let [baseline, hybrid] = &results.methods[..] else {
        panic!("expected baseline and hybrid");
    };
    let (b, h) = (&baseline.confusion.counts, &hybrid.confusion.counts);
    let col = |m: &[[u64; 4]; 4], s: CellState| -> u64 { m.iter().map(|row| row[s.index()]).sum() };
    let (d, st) = (CellState::Dynamic, CellState::Static);
    eprintln!(
        "predicted dynamic {} -> {}, static {} -> {}",
        col(b, d),
        col(h, d),
        col(b, st),
        col(h, st)
    );
    // Some dynamic answers of the DOGM are wrong in the tiny set and become static …
    assert!(col(h, d) < col(b, d), "no dynamic cell was corrected");
    assert!(col(h, st) > col(b, st));
    // … and what it flips is mostly what the ground truth calls static: precision goes up.
    let precision = |m: &[[u64; 4]; 4]| m[d.index()][d.index()] as f64 / col(m, d) as f64;
    assert!(
        precision(h) > precision(b),
        "dynamic precision {:.3} vs baseline {:.3}",
        precision(h),
        precision(b)
    );
}
