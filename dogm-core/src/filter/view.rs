//! Moving maps between grid frames: the integer ego-motion shift of the world-aligned filter grid
//! (spec §5) and nearest-neighbour resampling between any two [`GridFrame`]s (the ego-rotated
//! output view, history alignment, and mapping corrector output back onto the filter grid).
//!
//! Conventions:
//! - The filter grid is world-aligned and only ever *shifted* by whole cells
//!   ([`shift_cells`]); it is never resampled, so the filter state is not blurred and no sub-cell
//!   remainder is lost (the origin is recomputed from the exact ego position each cycle).
//! - Resampling is nearest-neighbour: target cell centre → world point → source cell. A convex
//!   mix would also be valid for probabilities, but nearest keeps maps bit-exact under pure
//!   translations by whole cells and never invents mixed states.
//! - Velocities (and their covariances) are rotated from the source frame's axes into the
//!   target frame's axes (`v_to = R(θ_from − θ_to)·v_from`, `Σ_to = R Σ R^T`), where θ is 0 for a
//!   world frame and the pose yaw for an ego frame.
//! - Target cells without a source cell get the `fill` probabilities and zero velocity.

use rayon::prelude::*;

use crate::grid::{DogMap, GridFrame, GridSpec, NUM_STATES};

/// Heading of a frame's x axis in the world (rad).
fn frame_yaw(f: &GridFrame) -> f64 {
    match f {
        GridFrame::World { .. } => 0.0,
        GridFrame::Ego { pose } => pose.yaw_rad,
    }
}

/// Precomputed mapping from the cells of a target frame to the cells of a source frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameMap {
    spec: GridSpec,
    from: GridFrame,
    to: GridFrame,
    to_sc: (f64, f64),
    from_sc: (f64, f64),
}

impl FrameMap {
    /// Mapping for two frames of the same grid geometry.
    pub fn new(spec: GridSpec, from: GridFrame, to: GridFrame) -> Self {
        FrameMap {
            spec,
            from,
            to,
            to_sc: frame_yaw(&to).sin_cos(),
            from_sc: frame_yaw(&from).sin_cos(),
        }
    }

    /// World point of the centre of target cell `(ix, iy)`.
    #[inline]
    pub fn target_center_world(&self, ix: usize, iy: usize) -> [f64; 2] {
        match &self.to {
            GridFrame::World { origin_cell } => self.spec.world_cell_center_m(*origin_cell, ix, iy),
            GridFrame::Ego { pose } => {
                let [ex, ey] = self.spec.ego_cell_center_m(ix, iy);
                let (ex, ey) = (f64::from(ex), f64::from(ey));
                let (s, c) = self.to_sc;
                [pose.x_m + c * ex - s * ey, pose.y_m + s * ex + c * ey]
            }
        }
    }

    /// Source cell index (`ix + side·iy`) for target cell `(ix, iy)`, `None` outside the source.
    #[inline]
    pub fn source_cell(&self, ix: usize, iy: usize) -> Option<usize> {
        let [wx, wy] = self.target_center_world(ix, iy);
        let cell = match &self.from {
            GridFrame::World { origin_cell } => self.spec.world_cell_of(*origin_cell, wx, wy),
            GridFrame::Ego { pose } => {
                let (s, c) = self.from_sc;
                let (dx, dy) = (wx - pose.x_m, wy - pose.y_m);
                let ex = c * dx + s * dy;
                let ey = -s * dx + c * dy;
                self.spec.ego_cell_of(ex as f32, ey as f32)
            }
        };
        cell.map(|(sx, sy)| self.spec.index(sx, sy))
    }

    /// (sin, cos) of the rotation taking source-axis vectors to target-axis vectors.
    pub fn velocity_rotation(&self) -> (f32, f32) {
        let a = frame_yaw(&self.from) - frame_yaw(&self.to);
        let (s, c) = a.sin_cos();
        (s as f32, c as f32)
    }
}

/// Resamples 4 channel-major probability planes from `from` to `to` (nearest; `fill` outside).
pub fn resample_probs(
    spec: &GridSpec,
    from: &GridFrame,
    src: &[f32],
    to: &GridFrame,
    dst: &mut [f32],
    fill: [f32; NUM_STATES],
) {
    let n = spec.cells();
    let side = spec.side();
    debug_assert!(src.len() >= NUM_STATES * n && dst.len() >= NUM_STATES * n);
    let map = FrameMap::new(*spec, *from, *to);
    let (p0, rest) = dst.split_at_mut(n);
    let (p1, rest) = rest.split_at_mut(n);
    let (p2, rest) = rest.split_at_mut(n);
    let p3 = &mut rest[..n];
    (
        p0.par_chunks_mut(side),
        p1.par_chunks_mut(side),
        p2.par_chunks_mut(side),
        p3.par_chunks_mut(side),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(iy, (r0, r1, r2, r3))| {
            for ix in 0..side {
                let v = match map.source_cell(ix, iy) {
                    Some(c) => [src[c], src[n + c], src[2 * n + c], src[3 * n + c]],
                    None => fill,
                };
                r0[ix] = v[0];
                r1[ix] = v[1];
                r2[ix] = v[2];
                r3[ix] = v[3];
            }
        });
}

/// Resamples a whole [`DogMap`] (probabilities, velocity mean and covariance) into `dst`'s frame.
/// `dst.spec` must equal `src.spec` (checked by the caller); `dst.timestamp_us` is copied.
pub fn resample_map(src: &DogMap, dst: &mut DogMap, fill: [f32; NUM_STATES]) {
    let spec = src.spec;
    let n = spec.cells();
    let side = spec.side();
    let map = FrameMap::new(spec, src.frame, dst.frame);
    let (s, c) = map.velocity_rotation();
    dst.timestamp_us = src.timestamp_us;
    let (p0, rest) = dst.planes.split_at_mut(n);
    let (p1, rest) = rest.split_at_mut(n);
    let (p2, rest) = rest.split_at_mut(n);
    let p3 = &mut rest[..n];
    let (vx, vy) = dst.vel_mean_mps.split_at_mut(n);
    let vy = &mut vy[..n];
    let (cxx, rest) = dst.vel_cov.split_at_mut(n);
    let (cyy, cxy) = rest.split_at_mut(n);
    let cxy = &mut cxy[..n];
    let sp = &src.planes;
    let sv = &src.vel_mean_mps;
    let sc = &src.vel_cov;
    (
        p0.par_chunks_mut(side),
        p1.par_chunks_mut(side),
        p2.par_chunks_mut(side),
        p3.par_chunks_mut(side),
        vx.par_chunks_mut(side),
        vy.par_chunks_mut(side),
        cxx.par_chunks_mut(side),
        cyy.par_chunks_mut(side),
        cxy.par_chunks_mut(side),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(iy, (r0, r1, r2, r3, rvx, rvy, rxx, ryy, rxy))| {
            for ix in 0..side {
                match map.source_cell(ix, iy) {
                    Some(k) => {
                        r0[ix] = sp[k];
                        r1[ix] = sp[n + k];
                        r2[ix] = sp[2 * n + k];
                        r3[ix] = sp[3 * n + k];
                        let (ux, uy) = (sv[k], sv[n + k]);
                        rvx[ix] = c * ux - s * uy;
                        rvy[ix] = s * ux + c * uy;
                        let (a, b, d) = (sc[k], sc[n + k], sc[2 * n + k]);
                        // R Σ Rᵀ with R = [[c, −s], [s, c]], Σ = [[a, d], [d, b]].
                        rxx[ix] = c * c * a - 2.0 * c * s * d + s * s * b;
                        ryy[ix] = s * s * a + 2.0 * c * s * d + c * c * b;
                        rxy[ix] = c * s * (a - b) + (c * c - s * s) * d;
                    }
                    None => {
                        r0[ix] = fill[0];
                        r1[ix] = fill[1];
                        r2[ix] = fill[2];
                        r3[ix] = fill[3];
                        rvx[ix] = 0.0;
                        rvy[ix] = 0.0;
                        rxx[ix] = 0.0;
                        ryy[ix] = 0.0;
                        rxy[ix] = 0.0;
                    }
                }
            }
        });
}

/// Shifts one plane for an origin change of `delta = new_origin − old_origin` cells, for the
/// cells `c0..c0 + dst.len()` of the new grid: `dst[ix, iy] = src[ix + dx, iy + dy]`, cells
/// coming from outside get `fill`. Works on any cell range (the engine shifts chunk by chunk,
/// right before the Bayes update of the chunk, so the shifted values are still in cache).
pub(crate) fn shift_cells(
    spec: &GridSpec,
    src: &[f32],
    dst: &mut [f32],
    c0: usize,
    delta: [i64; 2],
    fill: f32,
) {
    let side = spec.side();
    let side_i = side as i64;
    let end = c0 + dst.len();
    let mut c = c0;
    while c < end {
        let iy = c / side;
        let ix0 = c % side;
        let row_end = ((iy + 1) * side).min(end);
        let ix1 = ix0 + (row_end - c);
        let out = &mut dst[c - c0..row_end - c0];
        c = row_end;
        let sy = iy as i64 + delta[1];
        if sy < 0 || sy >= side_i {
            out.fill(fill);
            continue;
        }
        // Columns ix with a source column ix + dx inside the grid, clipped to ix0..ix1.
        let dx = delta[0];
        let lo = ((-dx).clamp(0, side_i) as usize).clamp(ix0, ix1);
        let hi = ((side_i - dx).clamp(0, side_i) as usize).clamp(lo, ix1);
        out[..lo - ix0].fill(fill);
        out[hi - ix0..].fill(fill);
        if lo < hi {
            let s0 = sy as usize * side + (lo as i64 + dx) as usize;
            out[lo - ix0..hi - ix0].copy_from_slice(&src[s0..s0 + (hi - lo)]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::EgoPose2;

    #[test]
    fn shift_moves_content_and_fills() -> Result<(), crate::error::GridError> {
        let spec = GridSpec::new(4.0, 1.0)?; // 4 × 4
        let src: Vec<f32> = (0..16).map(|v| v as f32).collect();
        let mut dst = vec![0.0; 16];
        shift_cells(&spec, &src, &mut dst, 0, [1, 0], -1.0);
        // dst[ix, iy] = src[ix + 1, iy]
        assert_eq!(&dst[0..4], &[1.0, 2.0, 3.0, -1.0]);
        shift_cells(&spec, &src, &mut dst, 0, [-1, 2], -1.0);
        assert_eq!(&dst[0..4], &[-1.0, 8.0, 9.0, 10.0]);
        assert_eq!(&dst[8..12], &[-1.0; 4]);
        shift_cells(&spec, &src, &mut dst, 0, [9, 0], -1.0);
        assert!(dst.iter().all(|v| *v == -1.0));
        // Any cell range (not row-aligned) gives the same values as the whole plane.
        for delta in [[1, 0], [-1, 2], [2, -1], [0, 0], [-3, -3], [5, 1]] {
            let mut whole = vec![0.0; 16];
            shift_cells(&spec, &src, &mut whole, 0, delta, -1.0);
            for (c0, c1) in [(0, 3), (3, 9), (9, 16), (5, 6)] {
                let mut part = vec![0.0; c1 - c0];
                shift_cells(&spec, &src, &mut part, c0, delta, -1.0);
                assert_eq!(
                    &part[..],
                    &whole[c0..c1],
                    "delta {delta:?} cells {c0}..{c1}"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn world_to_ego_and_back_is_identity_without_rotation() -> Result<(), crate::error::GridError> {
        let spec = GridSpec::new(8.0, 1.0)?;
        let pose = EgoPose2 {
            x_m: 10.0,
            y_m: -3.0,
            yaw_rad: 0.0,
        };
        let origin = spec.origin_cell_for(pose.x_m, pose.y_m);
        let world = GridFrame::World {
            origin_cell: origin,
        };
        let ego = GridFrame::Ego { pose };
        let n = spec.cells();
        let src: Vec<f32> = (0..4 * n).map(|v| v as f32).collect();
        let mut mid = vec![0.0; 4 * n];
        let mut back = vec![0.0; 4 * n];
        resample_probs(&spec, &world, &src, &ego, &mut mid, [0.25; 4]);
        resample_probs(&spec, &ego, &mid, &world, &mut back, [0.25; 4]);
        assert_eq!(src, back);
        Ok(())
    }

    #[test]
    fn velocity_rotates_into_ego_axes() -> Result<(), crate::error::GridError> {
        let spec = GridSpec::new(8.0, 1.0)?;
        let pose = EgoPose2 {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        let origin = spec.origin_cell_for(0.0, 0.0);
        let mut src = DogMap::filled(
            spec,
            GridFrame::World {
                origin_cell: origin,
            },
            [0.25; 4],
        );
        let n = spec.cells();
        src.vel_mean_mps[..n].fill(3.0); // +x world (east)
        src.vel_cov[..n].fill(4.0); // var_x
        let mut dst = DogMap::filled(spec, GridFrame::Ego { pose }, [0.25; 4]);
        resample_map(&src, &mut dst, [0.25; 4]);
        // Ego faces +y world, so world +x is ego −y.
        let c = spec.index(4, 4);
        assert!(dst.vel_mean_mps[c].abs() < 1e-5);
        assert!((dst.vel_mean_mps[n + c] + 3.0).abs() < 1e-5);
        assert!(dst.vel_cov[c].abs() < 1e-5 && (dst.vel_cov[n + c] - 4.0).abs() < 1e-5);
        Ok(())
    }
}
