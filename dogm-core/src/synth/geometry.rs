//! Planar geometry of the simulated world: vectors, arc-length paths, oriented boxes, rays.
//!
//! Conventions: the world is the nuScenes global frame flattened to the ground plane (x east,
//! y north, m); headings/yaws are counter-clockwise from +x (rad). A box's length runs along its
//! heading, its width across it (nuScenes `size = [w, l, h]`).

use nalgebra::Vector2;

/// A planar vector (m or m/s).
pub type V2 = Vector2<f64>;

/// `(cos a, sin a)`.
pub fn unit(a: f64) -> V2 {
    V2::new(a.cos(), a.sin())
}

/// `v` rotated counter-clockwise by `a`.
pub fn rotate(v: V2, a: f64) -> V2 {
    let (s, c) = a.sin_cos();
    V2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// `v` rotated by +90°.
pub fn perp(v: V2) -> V2 {
    V2::new(-v.y, v.x)
}

/// Planar cross product `a × b`.
pub fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Angle wrapped to `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let mut x = a % std::f64::consts::TAU;
    if x <= -std::f64::consts::PI {
        x += std::f64::consts::TAU;
    } else if x > std::f64::consts::PI {
        x -= std::f64::consts::TAU;
    }
    x
}

/// Distance along the ray `origin + t·dir` (`dir` unit) to the segment `a`–`b`, if it hits.
pub fn ray_segment(origin: V2, dir: V2, a: V2, b: V2) -> Option<f64> {
    let e = b - a;
    let denom = cross(dir, e);
    if denom.abs() < 1e-12 {
        return None;
    }
    let w = a - origin;
    let t = cross(w, e) / denom;
    let u = cross(w, dir) / denom;
    if t >= 0.0 && (0.0..=1.0).contains(&u) {
        Some(t)
    } else {
        None
    }
}

/// Distance from `p` to the segment `a`–`b` and the closest point on it.
pub fn point_segment(p: V2, a: V2, b: V2) -> (f64, V2) {
    let e = b - a;
    let l2 = e.norm_squared();
    let u = if l2 > 0.0 {
        ((p - a).dot(&e) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = a + e * u;
    ((p - q).norm(), q)
}

/// An oriented rectangle (a box footprint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// Centre (m).
    pub center: V2,
    /// Heading of the length axis (rad).
    pub yaw: f64,
    /// Extent along the heading (m).
    pub length: f64,
    /// Extent across the heading (m).
    pub width: f64,
}

impl OrientedBox {
    /// Corners counter-clockwise, starting front-left.
    pub fn corners(&self) -> [V2; 4] {
        let h = unit(self.yaw) * (self.length / 2.0);
        let n = perp(unit(self.yaw)) * (self.width / 2.0);
        [
            self.center + h + n,
            self.center - h + n,
            self.center - h - n,
            self.center + h - n,
        ]
    }

    /// Whether `p` lies inside or on the boundary (inclusive, like the devkit's points_in_box).
    pub fn contains(&self, p: V2) -> bool {
        let d = p - self.center;
        let h = unit(self.yaw);
        d.dot(&h).abs() <= self.length / 2.0 && cross(h, d).abs() <= self.width / 2.0
    }

    /// Nearest hit of the ray `origin + t·dir` with the box outline.
    pub fn ray_hit(&self, origin: V2, dir: V2) -> Option<f64> {
        let c = self.corners();
        let mut best: Option<f64> = None;
        for i in 0..4 {
            if let Some(t) = ray_segment(origin, dir, c[i], c[(i + 1) % 4]) {
                best = Some(best.map_or(t, |b: f64| b.min(t)));
            }
        }
        best
    }
}

/// A path sampled at (nearly) equal arc-length steps, with heading and curvature per sample.
#[derive(Debug, Clone, Default)]
pub struct Path {
    /// Sample positions (m).
    pub pts: Vec<V2>,
    /// Arc length at each sample (m), starting at 0.
    pub s: Vec<f64>,
    /// Tangent heading at each sample (rad, continuous: not wrapped).
    pub heading: Vec<f64>,
    /// Curvature at each sample (1/m, > 0 turning left).
    pub curvature: Vec<f64>,
}

/// Position, heading and curvature at one arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Position (m).
    pub pos: V2,
    /// Heading (rad).
    pub heading: f64,
    /// Curvature (1/m).
    pub curvature: f64,
}

impl Path {
    /// Resamples a polyline at `step` m, then smooths it (`smooth_iters` passes of a 5-point
    /// moving average, end points fixed) so that curvature is continuous through corners.
    pub fn from_polyline(vertices: &[V2], step: f64, smooth_iters: usize) -> Path {
        let mut pts: Vec<V2> = Vec::new();
        if vertices.is_empty() {
            return Path::default();
        }
        pts.push(vertices[0]);
        for w in vertices.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b - a).norm();
            if len < 1e-9 {
                continue;
            }
            let n = (len / step).ceil().max(1.0) as usize;
            for k in 1..=n {
                pts.push(a + (b - a) * (k as f64 / n as f64));
            }
        }
        for _ in 0..smooth_iters {
            let src = pts.clone();
            let n = src.len();
            for i in 2..n.saturating_sub(2) {
                pts[i] = (src[i - 2] + src[i - 1] + src[i] + src[i + 1] + src[i + 2]) / 5.0;
            }
        }
        Self::from_points(pts)
    }

    /// Builds arc length, heading and curvature from dense points.
    pub fn from_points(pts: Vec<V2>) -> Path {
        let n = pts.len();
        let mut s = vec![0.0; n];
        for i in 1..n {
            s[i] = s[i - 1] + (pts[i] - pts[i - 1]).norm();
        }
        let mut heading = vec![0.0; n];
        for i in 0..n {
            let a = pts[i.saturating_sub(1)];
            let b = pts[(i + 1).min(n - 1)];
            let d = b - a;
            heading[i] = if d.norm() > 1e-12 {
                d.y.atan2(d.x)
            } else if i > 0 {
                heading[i - 1]
            } else {
                0.0
            };
        }
        // Unwrap so that heading differences are small.
        for i in 1..n {
            let d = wrap_angle(heading[i] - heading[i - 1]);
            heading[i] = heading[i - 1] + d;
        }
        let mut curvature = vec![0.0; n];
        for i in 1..n.saturating_sub(1) {
            let ds = s[i + 1] - s[i - 1];
            if ds > 1e-9 {
                curvature[i] = (heading[i + 1] - heading[i - 1]) / ds;
            }
        }
        if n >= 2 {
            curvature[0] = curvature[1];
            curvature[n - 1] = curvature[n - 2];
        }
        Path {
            pts,
            s,
            heading,
            curvature,
        }
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// Index `i` with `s[i] <= s_m < s[i+1]` (clamped).
    fn segment_index(&self, s_m: f64) -> usize {
        let n = self.s.len();
        if n < 2 {
            return 0;
        }
        let i = self.s.partition_point(|&v| v <= s_m);
        i.saturating_sub(1).min(n - 2)
    }

    /// Interpolated point at arc length `s_m` (clamped to the path; extrapolates straight past
    /// the end).
    pub fn at(&self, s_m: f64) -> PathPoint {
        let n = self.pts.len();
        if n == 0 {
            return PathPoint {
                pos: V2::zeros(),
                heading: 0.0,
                curvature: 0.0,
            };
        }
        if n == 1 {
            return PathPoint {
                pos: self.pts[0],
                heading: self.heading[0],
                curvature: 0.0,
            };
        }
        if s_m >= self.length() {
            let h = self.heading[n - 1];
            return PathPoint {
                pos: self.pts[n - 1] + unit(h) * (s_m - self.length()),
                heading: h,
                curvature: 0.0,
            };
        }
        let i = self.segment_index(s_m.max(0.0));
        let ds = self.s[i + 1] - self.s[i];
        let u = if ds > 1e-12 {
            ((s_m.max(0.0) - self.s[i]) / ds).clamp(0.0, 1.0)
        } else {
            0.0
        };
        PathPoint {
            pos: self.pts[i] + (self.pts[i + 1] - self.pts[i]) * u,
            heading: self.heading[i] + (self.heading[i + 1] - self.heading[i]) * u,
            curvature: self.curvature[i] + (self.curvature[i + 1] - self.curvature[i]) * u,
        }
    }

    /// Arc length of the point of the path nearest to `p`, searched in `[s_lo, s_hi]`, and the
    /// distance to it.
    pub fn project(&self, p: V2, s_lo: f64, s_hi: f64) -> (f64, f64) {
        let n = self.pts.len();
        if n == 0 {
            return (0.0, f64::INFINITY);
        }
        let i0 = self.segment_index(s_lo.max(0.0));
        let i1 = (self.segment_index(s_hi.max(0.0)) + 1).min(n - 1);
        let mut best = (self.s[i0], f64::INFINITY);
        // Coarse scan every 4th sample, then refine around the best.
        let mut coarse = i0;
        let mut coarse_d = f64::INFINITY;
        let mut i = i0;
        while i <= i1 {
            let d = (self.pts[i] - p).norm_squared();
            if d < coarse_d {
                coarse_d = d;
                coarse = i;
            }
            i += 4;
        }
        let lo = coarse.saturating_sub(4).max(i0);
        let hi = (coarse + 4).min(i1);
        for j in lo..hi.max(lo + 1).min(n - 1) {
            let (d, q) = point_segment(p, self.pts[j], self.pts[j + 1]);
            if d < best.1 {
                best = (self.s[j] + (q - self.pts[j]).norm(), d);
            }
        }
        if n == 1 || lo >= n - 1 {
            best = (self.s[lo.min(n - 1)], (self.pts[lo.min(n - 1)] - p).norm());
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_range() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn ray_hits_segment_at_distance() {
        let t = ray_segment(
            V2::zeros(),
            V2::new(1.0, 0.0),
            V2::new(5.0, -1.0),
            V2::new(5.0, 1.0),
        );
        assert_eq!(t, Some(5.0));
        assert_eq!(
            ray_segment(
                V2::zeros(),
                V2::new(-1.0, 0.0),
                V2::new(5.0, -1.0),
                V2::new(5.0, 1.0)
            ),
            None
        );
    }

    #[test]
    fn box_contains_and_ray() {
        let b = OrientedBox {
            center: V2::new(10.0, 0.0),
            yaw: std::f64::consts::FRAC_PI_2,
            length: 4.0,
            width: 2.0,
        };
        assert!(b.contains(V2::new(10.9, 1.9)));
        assert!(!b.contains(V2::new(11.1, 0.0)));
        let t = b
            .ray_hit(V2::zeros(), V2::new(1.0, 0.0))
            .unwrap_or(f64::NAN);
        assert!((t - 9.0).abs() < 1e-12);
    }

    #[test]
    fn path_quarter_circle_curvature() {
        // A right-angle corner smoothed: total heading change is 90°, curvature positive (left).
        let p = Path::from_polyline(
            &[V2::new(0.0, 0.0), V2::new(20.0, 0.0), V2::new(20.0, 20.0)],
            0.5,
            20,
        );
        let end = p.heading.last().copied().unwrap_or(0.0);
        assert!((end - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        assert!(p.curvature.iter().all(|&k| k > -1e-9));
        let mid = p.at(p.length() / 2.0);
        assert!(mid.curvature > 0.05);
        let (s, d) = p.project(V2::new(10.0, 0.3), 0.0, p.length());
        assert!((s - 10.0).abs() < 0.05 && (d - 0.3).abs() < 1e-6, "{s} {d}");
    }
}
