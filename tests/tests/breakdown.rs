//! The open-loop breakdown (`evaluator::breakdown`, `evaluator --breakdown`) on the tiny synthetic
//! dataset, with two hand-made correctors whose fused result is known from Table I alone:
//! - "always dynamic, confidence 1": every observed cell the fusion consults becomes dynamic —
//!   static and dynamic cells (c = 1 > c_min) and free cells with a measurement within `d_min` —
//!   while free cells without one stay free (cells outside the ego-rotated view, which the
//!   network does not see, keep their state);
//! - "copy the current map": the network's arg-max is the baseline's own map (up to the
//!   ego ↔ world resampling), so the network-alone scores match the baseline's.
//!
//! The groups must partition the observed cells exactly as the baseline's confusion matrix does.

use dogm_core::corrector::Corrector;
use dogm_core::error::CorrectorError;
use dogm_core::grid::{CellState, GridSpec, NUM_STATES};
use evaluator::breakdown::{Breakdown, breakdown_markdown, open_loop_breakdown};

/// Answers every cell with one fixed state at confidence 1.
struct Constant(CellState);

impl Corrector for Constant {
    fn history_len(&self) -> usize {
        1
    }
    fn correct(
        &mut self,
        spec: &GridSpec,
        _stack: &[f32],
        probs_out: &mut [f32],
    ) -> Result<(), CorrectorError> {
        let n = spec.cells();
        probs_out.fill(0.0);
        probs_out[self.0.index() * n..(self.0.index() + 1) * n].fill(1.0);
        Ok(())
    }
}

/// Answers with the current map's own probabilities (the stack's first four channels).
struct Copy;

impl Corrector for Copy {
    fn history_len(&self) -> usize {
        1
    }
    fn correct(
        &mut self,
        spec: &GridSpec,
        stack: &[f32],
        probs_out: &mut [f32],
    ) -> Result<(), CorrectorError> {
        let n4 = NUM_STATES * spec.cells();
        probs_out.copy_from_slice(&stack[..n4]);
        Ok(())
    }
}

fn breakdown_with(corrector: &mut dyn Corrector) -> Breakdown {
    let tmp = tempfile::tempdir().expect("tempdir");
    let f = e2e_tests::eval_fixture(tmp.path(), &[]).expect("tiny dataset and config");
    let mut seen = Vec::new();
    let b = open_loop_breakdown(&f.db, &f.names, &f.eval, f.run_settings(), corrector, |s| {
        seen.push(s.to_owned())
    })
    .expect("breakdown");
    assert_eq!(seen, f.names, "one progress call per scene, in order");
    b
}

/// The groups partition the observed cells like the baseline's confusion matrix.
fn check_partition(b: &Breakdown) {
    let mut by_pair = [[0u64; NUM_STATES]; NUM_STATES];
    for g in &b.groups {
        let c = &g.counts;
        assert_eq!(c.network.iter().sum::<u64>(), c.cells, "{g:?}");
        assert_eq!(c.fused.iter().sum::<u64>(), c.cells, "{g:?}");
        assert!(c.network_confident.iter().sum::<u64>() <= c.cells, "{g:?}");
        assert_ne!(
            g.gt,
            CellState::Unknown,
            "unknown GT is not observed: {g:?}"
        );
        by_pair[g.gt.index()][g.baseline.index()] += c.cells;
    }
    assert_eq!(by_pair, b.baseline.counts, "groups vs baseline confusion");
    assert!(b.keyframes > 0 && b.baseline.observed_cells() > 0);
}

#[test]
fn always_dynamic_flips_exactly_what_table_one_allows() {
    let b = breakdown_with(&mut Constant(CellState::Dynamic));
    check_partition(&b);
    let mut consulted = 0;
    for g in &b.groups {
        let c = &g.counts;
        let (u, d) = (CellState::Unknown.index(), CellState::Dynamic.index());
        // Cells outside the ego-rotated view (grid corners) get "unknown" from the resampling:
        // Table I keeps the baseline's state there.
        assert_eq!(c.network[d] + c.network[u], c.cells, "{g:?}");
        assert!(
            c.network[d] * 10 >= c.cells * 9,
            "mostly inside the view: {g:?}"
        );
        assert_eq!(c.network_confident[d] + c.network_confident[u], c.cells);
        let consults = match g.baseline {
            CellState::Static | CellState::Dynamic => true,
            CellState::Free => g.near,
            CellState::Unknown => false,
        };
        if g.baseline == CellState::Dynamic {
            assert_eq!(c.fused[d], c.cells, "{g:?}");
            consulted += c.cells;
        } else if consults {
            assert_eq!(c.fused[d], c.network[d], "{g:?}");
            assert_eq!(c.fused[g.baseline.index()], c.network[u], "{g:?}");
            consulted += c.network[d];
        } else {
            assert_eq!(c.fused[g.baseline.index()], c.cells, "{g:?}");
        }
    }
    // The fused confusion's dynamic column is every consulted cell.
    let fused_dynamic: u64 = (0..NUM_STATES)
        .map(|gt| b.fused.counts[gt][CellState::Dynamic.index()])
        .sum();
    assert_eq!(fused_dynamic, consulted);
    assert!(
        b.groups
            .iter()
            .any(|g| g.baseline == CellState::Free && g.near && g.counts.cells > 0),
        "the tiny set has free cells next to measurements"
    );
    // No network can beat the perfect one through Table I: same ground-truth dynamic cells, at
    // most its true positives, and it adds no false ones (occupancy is never removed, so a
    // baseline-dynamic cell is static or dynamic in the ground truth and c = 1 flips it).
    let (perfect, fused) = (b.perfect.metrics(), b.fused.metrics());
    let (pi, fi) = (
        perfect.iou.dynamic.expect("defined"),
        fused.iou.dynamic.expect("defined"),
    );
    assert!(pi >= fi, "perfect {pi:.4} vs always-dynamic {fi:.4}");
    assert_eq!(perfect.precision.dynamic, Some(1.0));
    let md = breakdown_markdown(&b);
    assert!(md.contains("perfect network, open loop"));
    assert!(md.contains("network alone") && md.contains("| dynamic | free | yes |"));
}

#[test]
fn copying_the_map_scores_like_the_baseline() {
    let b = breakdown_with(&mut Copy);
    check_partition(&b);
    let (base, net) = (b.baseline.metrics(), b.network.metrics());
    for (what, x, y) in [
        ("free", base.iou.free, net.iou.free),
        ("static", base.iou.static_, net.iou.static_),
    ] {
        let (x, y) = (x.expect("defined"), y.expect("defined"));
        // Nearest-neighbour world → ego → world moves a few cells near rotated edges only.
        assert!(
            (x - y).abs() < 0.03,
            "{what} IoU baseline {x:.4} vs copy {y:.4}"
        );
    }
    // Table I with s_N = s_G keeps the map, except where the round trip lands on a neighbour.
    let fused = b.fused.metrics();
    let (x, y) = (
        base.iou.static_.expect("defined"),
        fused.iou.static_.expect("defined"),
    );
    assert!(
        (x - y).abs() < 0.03,
        "static IoU baseline {x:.4} vs fused {y:.4}"
    );
}
