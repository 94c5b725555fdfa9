//! Heuristic fusion of the conventional DOGM with a corrector's output: paper Table I (spec §9).
//!
//! Per cell, with `s_G` the DOGM's arg-max, `s_N` the corrector's arg-max, `c` its probability
//! and `d` the distance to the nearest current measurement (`d_meas`):
//! ```text
//! s_G = U : U                                   (only observed cells may change)
//! s_G = F : s_N ∈ {U,F} → F;  S → S if NEAR(d) else F;  D → D if NEAR(d) else F
//! s_G = S : s_N ∈ {U,F,S} → S;  D → D if c > c_min else S
//! s_G = D : s_N ∈ {U,F,D} → D;  S → S if c > c_min else D
//! ```
//! `NEAR(d)` is `d ≤ d_min` ([`NearRule::Text`], the paper's rule text, default) or `d > d_min`
//! ([`NearRule::Table`], the literal table). Occupancy is never removed; S ↔ D flips need
//! confidence; free → occupied needs a nearby measurement.
//!
//! One extension [D], off by default: for `s_G = F, s_N = D` NEAR may use a wider distance
//! `dynamic_d_min` ≥ `d_min`, and a cell NEAR only under that wider distance also needs
//! `c > dynamic_far_c_min`. It lets confident dynamic answers reach further from a detection
//! (moving objects are larger than a detection's neighbourhood) without widening free → static,
//! whose answers accumulate as static occupancy over the cycles.
//!
//! [`write_back`] turns the fused labels into the filter's next prior: a cell whose label changed
//! becomes `clamp((1−β)·P + β·e_fused)`; cells newly labelled dynamic are reported so the particle
//! filter gives them unassociated births (spec §7).

use crate::error::FilterError;
use crate::filter::bayes::clamp_normalise;
use crate::filter::config::{FusionParams, NearRule};
use crate::grid::{CellState, NUM_STATES, argmax_state, cell_vector};

/// NEAR(d) under the configured reading, at distance `d_min_m`.
#[inline]
fn near_within(d_meas_m: f32, d_min_m: f32, rule: NearRule) -> bool {
    match rule {
        NearRule::Text => d_meas_m <= d_min_m,
        NearRule::Table => d_meas_m > d_min_m,
    }
}

/// NEAR(d) under the configured reading (Table I's, at `d_min`).
#[inline]
pub fn is_near(d_meas_m: f32, p: &FusionParams) -> bool {
    near_within(d_meas_m, p.d_min_m, p.near_rule)
}

/// NEAR for a free cell the network calls dynamic at confidence `confidence`: [`is_near`], or
/// within `dynamic_d_min` with `c > dynamic_far_c_min` (module doc; equal to [`is_near`] with the
/// default parameters).
#[inline]
pub fn is_near_dynamic(d_meas_m: f32, confidence: f32, p: &FusionParams) -> bool {
    is_near(d_meas_m, p)
        || (near_within(d_meas_m, p.dynamic_d_min_m, p.near_rule)
            && confidence > p.dynamic_far_c_min)
}

/// Table I for one cell, with `d_meas` read through [`is_near`] (free → static) and
/// [`is_near_dynamic`] (free → dynamic).
#[inline]
pub fn fuse_cell(
    s_g: CellState,
    s_n: CellState,
    confidence: f32,
    d_meas_m: f32,
    p: &FusionParams,
) -> CellState {
    let near = match s_n {
        CellState::Dynamic => is_near_dynamic(d_meas_m, confidence, p),
        _ => is_near(d_meas_m, p),
    };
    fuse_cell_near(s_g, s_n, confidence, near, p.c_min)
}

/// Table I for one cell with NEAR already decided for this answer `s_n`.
#[inline]
fn fuse_cell_near(
    s_g: CellState,
    s_n: CellState,
    confidence: f32,
    near: bool,
    c_min: f32,
) -> CellState {
    use CellState::*;
    match (s_g, s_n) {
        (Unknown, _) => Unknown,
        (Free, Unknown | Free) => Free,
        (Free, Static | Dynamic) => {
            if near {
                s_n
            } else {
                Free
            }
        }
        (Static, Unknown | Free | Static) => Static,
        (Static, Dynamic) => {
            if confidence > c_min {
                Dynamic
            } else {
                Static
            }
        }
        (Dynamic, Unknown | Free | Dynamic) => Dynamic,
        (Dynamic, Static) => {
            if confidence > c_min {
                Static
            } else {
                Dynamic
            }
        }
    }
}

/// Arg-max state and its probability of a 4-vector.
#[inline]
pub fn label_and_confidence(p: [f32; NUM_STATES]) -> (CellState, f32) {
    let s = argmax_state(p);
    (s, p[s.index()])
}

/// Fuses two grids cell by cell. `dogm_planes` and `net_probs` are `4 × cells` channel-major in
/// the same frame, `d_meas_m` has one entry per cell; writes the fused labels (channel indices).
pub fn fuse_grid(
    dogm_planes: &[f32],
    net_probs: &[f32],
    d_meas_m: &[f32],
    p: &FusionParams,
    fused_out: &mut [u8],
) -> Result<(), FilterError> {
    let n = fused_out.len();
    if dogm_planes.len() != NUM_STATES * n
        || net_probs.len() != NUM_STATES * n
        || d_meas_m.len() != n
    {
        return Err(FilterError::Shape(format!(
            "fuse_grid: {} cells but dogm {} / net {} / d_meas {} values",
            n,
            dogm_planes.len(),
            net_probs.len(),
            d_meas_m.len()
        )));
    }
    for c in 0..n {
        let (s_n, conf) = label_and_confidence(cell_vector(net_probs, n, c));
        fused_out[c] = fuse_cell(
            argmax_state(cell_vector(dogm_planes, n, c)),
            s_n,
            conf,
            d_meas_m[c],
            p,
        ) as u8;
    }
    Ok(())
}

/// Writes fused labels back into `planes` (channel-major, `4 × cells`): cells whose arg-max
/// differs from `fused[c]` become `clamp((1−β)·P + β·e_fused)`. Sets `newly_dynamic[c]` for cells
/// that turned dynamic (and clears it elsewhere). Returns the number of changed cells.
pub fn write_back(
    planes: &mut [f32],
    fused: &[u8],
    beta: f32,
    p_min: f32,
    p_max: f32,
    newly_dynamic: &mut [bool],
) -> usize {
    let n = fused.len();
    let mut changed = 0;
    for c in 0..n {
        let p = cell_vector(planes, n, c);
        let s_g = argmax_state(p);
        let s_f = CellState::from_index(fused[c] as usize).unwrap_or(s_g);
        newly_dynamic[c] = false;
        if s_f == s_g {
            continue;
        }
        changed += 1;
        let mut q = p.map(|v| (1.0 - beta) * v);
        q[s_f.index()] += beta;
        let q = clamp_normalise(q, p_min, p_max, p);
        for (k, v) in q.iter().enumerate() {
            planes[k * n + c] = *v;
        }
        newly_dynamic[c] = s_f == CellState::Dynamic;
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_never_changes() {
        let p = FusionParams::default();
        for s_n in CellState::ALL {
            assert_eq!(
                fuse_cell(CellState::Unknown, s_n, 1.0, 0.0, &p),
                CellState::Unknown
            );
        }
    }

    #[test]
    fn write_back_moves_argmax_and_flags_new_dynamic() {
        // 2 cells: static cell flipped to dynamic, free cell kept.
        let mut planes = vec![0.05, 0.05, 0.05, 0.85, 0.85, 0.05, 0.05, 0.05];
        let mut nd = vec![false; 2];
        let changed = write_back(&mut planes, &[3, 1], 0.9, 0.01, 0.97, &mut nd);
        assert_eq!(changed, 1);
        assert!(nd[0] && !nd[1]);
        let p0 = [planes[0], planes[2], planes[4], planes[6]];
        assert_eq!(argmax_state(p0), CellState::Dynamic);
        assert!((p0.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(
            [planes[1], planes[3], planes[5], planes[7]],
            [0.05, 0.85, 0.05, 0.05]
        );
    }
}
