//! The four-state Bayes filter per cell (spec §6, paper eq. 2).
//!
//! - Prediction: `P⁻ = P·T(Δt)` with `T(Δt) = expm(Q·Δt)` (row vector, `T[i][j] = P(j | i)`);
//!   the matrix exponential is nalgebra's Padé implementation, computed in f64 once per cycle.
//! - Update: `P⁺ ∝ P⁻ ⊙ L`, then [`clamp_normalise`] into `[p_min, p_max]`.
//!
//! [`clamp_normalise`] is a projection that is exact in one pass: after clamping every entry, an
//! excess is taken from the entries above `p_min` in proportion to their headroom, a deficit is
//! given to the entries below `p_max` in proportion to theirs. The result sums to 1 and stays in
//! range (needs `4·p_min ≤ 1 ≤ 4·p_max`, which the config checks); plain "clamp, then divide by
//! the sum" can leave the range again.

use nalgebra::Matrix4;

use crate::grid::NUM_STATES;

/// Row-stochastic transition matrix for a step of `dt_s` seconds (f32, row = from).
pub fn transition_matrix(rates_per_s: &Matrix4<f64>, dt_s: f64) -> [[f32; NUM_STATES]; NUM_STATES] {
    let t = (rates_per_s * dt_s).exp();
    let mut out = [[0.0f32; NUM_STATES]; NUM_STATES];
    for (i, row) in out.iter_mut().enumerate() {
        // Guard against tiny negative round-off and renormalise the row in f64.
        let mut s = 0.0;
        for j in 0..NUM_STATES {
            s += t[(i, j)].max(0.0);
        }
        for (j, v) in row.iter_mut().enumerate() {
            *v = (t[(i, j)].max(0.0) / s) as f32;
        }
    }
    out
}

/// `p·T` for a row vector `p`.
#[inline(always)]
pub fn predict(p: [f32; NUM_STATES], t: &[[f32; NUM_STATES]; NUM_STATES]) -> [f32; NUM_STATES] {
    let mut out = [0.0; NUM_STATES];
    for (i, pi) in p.iter().enumerate() {
        for j in 0..NUM_STATES {
            out[j] += pi * t[i][j];
        }
    }
    out
}

/// Normalises `p` to sum 1 and projects it into `[p_min, p_max]` keeping the sum (see module
/// doc). A non-positive or non-finite sum yields `fallback`.
///
/// Written without data-dependent branches (selects only) so that the per-cell loops that call
/// it vectorise.
#[inline(always)]
pub fn clamp_normalise(
    p: [f32; NUM_STATES],
    p_min: f32,
    p_max: f32,
    fallback: [f32; NUM_STATES],
) -> [f32; NUM_STATES] {
    let s = p[0] + p[1] + p[2] + p[3];
    let ok = s > 0.0 && s < f32::INFINITY;
    let inv = 1.0 / s;
    // `max`/`min` equal `clamp` for the finite values that matter (a NaN here means `!ok`).
    let q = p.map(|v| (v * inv).max(p_min).min(p_max));
    let sum = q[0] + q[1] + q[2] + q[3];
    let n = NUM_STATES as f32;
    // Excess: shrink the headroom above p_min; deficit: shrink the headroom below p_max.
    let excess = sum > 1.0;
    let (num, den) = if excess {
        (1.0 - n * p_min, sum - n * p_min)
    } else {
        (n * p_max - 1.0, n * p_max - sum)
    };
    let f = num / den;
    let mut out = [0.0f32; NUM_STATES];
    for k in 0..NUM_STATES {
        let v = if excess {
            p_min + (q[k] - p_min) * f
        } else {
            p_max - (p_max - q[k]) * f
        };
        let v = if sum == 1.0 { q[k] } else { v };
        out[k] = if ok { v } else { fallback[k] };
    }
    out
}

/// Prediction, update and clamp for one chunk of cells (SoA slices of equal length):
/// `P ← clamp_normalise((P·T) ⊙ L)`; with `kappa > 0` the predicted `P_D` is first raised to
/// `kappa·min(1, m_pred)`. `L` is 1 in cells without evidence, which makes the update a no-op.
#[allow(clippy::too_many_arguments)]
pub(crate) fn predict_update(
    p: [&mut [f32]; NUM_STATES],
    l: [&[f32]; NUM_STATES],
    m_pred: &[f32],
    t: &[[f32; NUM_STATES]; NUM_STATES],
    kappa: f32,
    p_min: f32,
    p_max: f32,
    prior: [f32; NUM_STATES],
) {
    // Two monomorphic loops, so that neither carries the coupling test.
    if kappa > 0.0 {
        predict_update_impl::<true>(p, l, m_pred, t, kappa, p_min, p_max, prior);
    } else {
        predict_update_impl::<false>(p, l, m_pred, t, kappa, p_min, p_max, prior);
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn predict_update_impl<const COUPLED: bool>(
    p: [&mut [f32]; NUM_STATES],
    l: [&[f32]; NUM_STATES],
    m_pred: &[f32],
    t: &[[f32; NUM_STATES]; NUM_STATES],
    kappa: f32,
    p_min: f32,
    p_max: f32,
    prior: [f32; NUM_STATES],
) {
    let [p0, p1, p2, p3] = p;
    let n = p0.len();
    let (p1, p2, p3) = (&mut p1[..n], &mut p2[..n], &mut p3[..n]);
    let (l0, l1, l2, l3) = (&l[0][..n], &l[1][..n], &l[2][..n], &l[3][..n]);
    let m_pred = &m_pred[..n];
    let t = *t;
    for i in 0..n {
        let x = [p0[i], p1[i], p2[i], p3[i]];
        let mut q = predict(x, &t);
        if COUPLED {
            q[3] = q[3].max(kappa * m_pred[i].min(1.0));
        }
        q[0] *= l0[i];
        q[1] *= l1[i];
        q[2] *= l2[i];
        q[3] *= l3[i];
        let r = clamp_normalise(q, p_min, p_max, prior);
        p0[i] = r[0];
        p1[i] = r[1];
        p2[i] = r[2];
        p3[i] = r[3];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::config::BayesConfig;

    #[test]
    fn transition_matches_spec_numbers() -> Result<(), crate::error::ConfigError> {
        // Golden values: spec/dogm.md §6, "Numeric T for Δt = 0.1 s" (3 decimals).
        let p = BayesConfig::default().validate()?;
        let t = transition_matrix(&p.rates_per_s, 0.1);
        let want = [
            [1.0, 0.0, 0.0, 0.0],
            [0.050, 0.916, 0.001, 0.033],
            [0.030, 0.001, 0.961, 0.008],
            [0.090, 0.124, 0.042, 0.743],
        ];
        for i in 0..4 {
            let row_sum: f32 = t[i].iter().sum();
            assert!((row_sum - 1.0).abs() < 1e-6);
            for j in 0..4 {
                assert!(
                    (t[i][j] - want[i][j]).abs() < 1.5e-3,
                    "T[{i}][{j}] = {}",
                    t[i][j]
                );
            }
        }
        Ok(())
    }

    #[test]
    fn zero_dt_is_identity() -> Result<(), crate::error::ConfigError> {
        let p = BayesConfig::default().validate()?;
        let t = transition_matrix(&p.rates_per_s, 0.0);
        for (i, row) in t.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert_eq!(*v, if i == j { 1.0 } else { 0.0 });
            }
        }
        Ok(())
    }

    #[test]
    fn clamp_normalise_stays_in_range_and_sums_to_one() {
        let fb = [0.97, 0.01, 0.01, 0.01];
        for p in [
            [1.0, 0.0, 0.0, 0.0],
            [0.98, 0.005, 0.005, 0.01],
            [0.3, 0.3, 0.3, 0.1],
            [0.001, 0.001, 0.997, 0.001],
            [5.0, 1e-9, 1e-9, 3.0],
            [0.0, 0.0, 0.5, 0.5],
        ] {
            let q = clamp_normalise(p, 0.01, 0.97, fb);
            let s: f32 = q.iter().sum();
            assert!((s - 1.0).abs() < 1e-6, "{p:?} -> {q:?}");
            assert!(
                q.iter().all(|v| (0.01 - 1e-7..=0.97 + 1e-7).contains(v)),
                "{p:?} -> {q:?}"
            );
        }
        assert_eq!(clamp_normalise([0.0; 4], 0.01, 0.97, fb), fb);
        assert_eq!(
            clamp_normalise([f32::NAN, 0.0, 0.0, 0.0], 0.01, 0.97, fb),
            fb
        );
    }

    #[test]
    fn clamp_normalise_keeps_interior_vectors() {
        let p = [0.1, 0.2, 0.3, 0.4];
        let q = clamp_normalise(p, 0.01, 0.97, [0.25; 4]);
        for k in 0..4 {
            assert!((p[k] - q[k]).abs() < 1e-7);
        }
    }
}
