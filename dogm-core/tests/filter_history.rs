//! History alignment: a known blob moves by exactly the ego displacement in the ego-aligned
//! stack (translation and yaw), and the engine's own stack matches.

mod filter_support;

use dogm_core::filter::History;
use dogm_core::grid::{CellState, DogMap, EgoPose2, GridFrame, GridSpec};
use filter_support::*;

const PRIOR: [f32; 4] = [0.97, 0.01, 0.01, 0.01];
const STATIC: [f32; 4] = [0.01, 0.01, 0.97, 0.01];

/// A world-frame map around `pose` with a static blob on the given world cells.
fn map_with_blob(spec: GridSpec, pose: &EgoPose2, blob_world: &[[f64; 2]]) -> DogMap {
    let origin = spec.origin_cell_for(pose.x_m, pose.y_m);
    let mut m = DogMap::filled(
        spec,
        GridFrame::World {
            origin_cell: origin,
        },
        PRIOR,
    );
    for p in blob_world {
        if let Some((ix, iy)) = spec.world_cell_of(origin, p[0], p[1]) {
            m.set_probs(spec.index(ix, iy), STATIC);
        }
    }
    m
}

/// Ego-frame centres of the static cells of block `k` of a stack.
fn static_cells(spec: &GridSpec, stack: &[f32], k: usize) -> Vec<[f32; 2]> {
    let n = spec.cells();
    let side = spec.side();
    let b = &stack[4 * k * n..4 * (k + 1) * n];
    let mut out = Vec::new();
    for iy in 0..side {
        for ix in 0..side {
            let c = spec.index(ix, iy);
            let p = [b[c], b[n + c], b[2 * n + c], b[3 * n + c]];
            if dogm_core::grid::argmax_state(p) == CellState::Static {
                out.push(spec.ego_cell_center_m(ix, iy));
            }
        }
    }
    out
}

#[test]
fn pure_translation_moves_the_blob_by_the_displacement() -> TestResult {
    let spec = ci_grid();
    let res = f64::from(spec.resolution_m);
    let p0 = EgoPose2 {
        x_m: 40.0,
        y_m: 8.0,
        yaw_rad: 0.0,
    };
    // Blob: 3 × 2 world cells (45.0 and 9.0 are cell centres at 0.4 m).
    let blob: Vec<[f64; 2]> = (0..3)
        .flat_map(|i| (0..2).map(move |j| [45.0 + res * i as f64, 9.0 + res * j as f64]))
        .collect();
    let mut h = History::new(spec, 3, PRIOR);
    h.push(&map_with_blob(spec, &p0, &blob))?;
    h.push(&map_with_blob(spec, &p0, &[]))?;
    // Ego moved by (+2.4, −1.2) m, a whole number of cells.
    let p1 = EgoPose2 {
        x_m: 42.4,
        y_m: 6.8,
        yaw_rad: 0.0,
    };
    let stack = h.stack(&p1, 3);
    assert!(static_cells(&spec, &stack, 0).is_empty());
    let old = static_cells(&spec, &stack, 1);
    assert_eq!(old.len(), blob.len());
    for w in &blob {
        let want = [(w[0] - p1.x_m) as f32, (w[1] - p1.y_m) as f32];
        assert!(
            old.iter()
                .any(|e| (e[0] - want[0]).abs() < 1e-4 && (e[1] - want[1]).abs() < 1e-4),
            "blob cell {w:?} expected at ego {want:?}, found {old:?}"
        );
    }
    // Third slot never filled: the prior everywhere.
    let n = spec.cells();
    assert!(stack[8 * n..9 * n].iter().all(|v| *v == PRIOR[0]));
    Ok(())
}

#[test]
fn yaw_rotates_the_blob_about_the_ego() -> TestResult {
    let spec = ci_grid();
    let p0 = EgoPose2 {
        x_m: 0.0,
        y_m: 0.0,
        yaw_rad: 0.0,
    };
    // One blob cell 6 m ahead (world +x).
    let blob = [[6.2, 0.2]];
    let mut h = History::new(spec, 2, PRIOR);
    h.push(&map_with_blob(spec, &p0, &blob))?;
    for (yaw, want) in [
        (std::f64::consts::FRAC_PI_2, [0.2f32, -6.2f32]), // world +x is ego −y after a left turn
        (std::f64::consts::PI, [-6.2, -0.2]),
    ] {
        let p1 = EgoPose2 {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: yaw,
        };
        let cells = static_cells(&spec, &h.stack(&p1, 1), 0);
        assert_eq!(cells.len(), 1, "yaw {yaw}: {cells:?}");
        assert!(
            (cells[0][0] - want[0]).abs() < 1e-4 && (cells[0][1] - want[1]).abs() < 1e-4,
            "yaw {yaw}: {cells:?}"
        );
    }
    // A general pose: the blob's ego position is ego_from_world of its world centre, to within
    // half a cell (nearest sampling).
    let p1 = EgoPose2 {
        x_m: 1.3,
        y_m: -0.7,
        yaw_rad: 0.52,
    };
    let cells = static_cells(&spec, &h.stack(&p1, 1), 0);
    let want = p1.ego_from_world(blob[0][0], blob[0][1]);
    assert!(!cells.is_empty());
    for c in &cells {
        let d = (f64::from(c[0]) - want[0]).hypot(f64::from(c[1]) - want[1]);
        assert!(
            d <= 0.5 * f64::from(spec.resolution_m) * 2f64.sqrt() + 1e-6,
            "{c:?} vs {want:?}"
        );
    }
    Ok(())
}

#[test]
fn engine_stack_holds_current_then_previous_outputs() -> TestResult {
    use dogm_core::corrector::Corrector;
    use dogm_core::error::CorrectorError;
    use dogm_core::filter::DogmConfig;
    // A corrector that agrees with the current map (copies block 0) and records its input.
    struct Echo(Vec<Vec<f32>>);
    impl Corrector for Echo {
        fn history_len(&self) -> usize {
            3
        }
        fn correct(
            &mut self,
            spec: &GridSpec,
            stack: &[f32],
            out: &mut [f32],
        ) -> Result<(), CorrectorError> {
            self.0.push(stack.to_vec());
            out.copy_from_slice(&stack[..4 * spec.cells()]);
            Ok(())
        }
    }
    let mut dogm = engine(ci_grid(), &DogmConfig::default())?;
    let mut r = rng(7);
    let mut echo = Echo(Vec::new());
    let wall: Vec<([f64; 2], [f64; 2])> = (0..11)
        .map(|i| ([8.0, -2.0 + 0.4 * i as f64], [0.0, 0.0]))
        .collect();
    let mut views = Vec::new();
    for k in 0..4 {
        let ego = EgoPose2 {
            x_m: 0.8 * k as f64,
            y_m: 0.0,
            yaw_rad: 0.1 * k as f64,
        };
        dogm.step(&front_cycle(k, ego, &wall), &mut r, Some(&mut echo))?;
        views.push(dogm.ego_view_map());
    }
    let n4 = 4 * ci_grid().cells();
    let last = echo.0.last().ok_or("corrector never called")?;
    // Block 0 = current map in the current ego view (the echo made fusion a no-op).
    assert_eq!(&last[..n4], &views[3].planes[..]);
    // Block 1 = previous output, re-aligned into the current view: the wall's static cells in
    // both coincide to within one cell.
    let spec = ci_grid();
    let cur = static_cells(&spec, last, 0);
    let prev = static_cells(&spec, last, 1);
    assert!(!cur.is_empty() && !prev.is_empty());
    for p in &prev {
        assert!(
            cur.iter()
                .any(|c| (c[0] - p[0]).abs() <= 0.41 && (c[1] - p[1]).abs() <= 0.41),
            "{p:?}"
        );
    }
    assert_eq!(dogm.corrector_stack().map(|s| s.len()), Some(3 * n4));
    Ok(())
}
