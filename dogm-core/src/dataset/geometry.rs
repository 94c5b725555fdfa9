//! Poses and rotations of the nuScenes frame chain, with nalgebra.
//!
//! Frames (nuScenes spec §3): *sensor* (radar: x forward, y left) → *ego* (rear-axle midpoint,
//! x forward) via `calibrated_sensor` → *global* via the `ego_pose` of the **same** sample_data.
//! `p_global = R_ep (R_cs p_s + t_cs) + t_ep`. Quaternions are stored scalar-first
//! `[w, x, y, z]`; nalgebra's `Quaternion::new(w, i, j, k)` takes the same order.
//!
//! The *flat* ego frame is the ego frame with roll and pitch removed: origin `t_ep`, rotation
//! the yaw-only quaternion `[cos(ψ/2), 0, 0, sin(ψ/2)]` with `ψ = yaw(q_ep)` (the devkit's
//! `use_flat_vehicle_coordinates`). Bird's-eye-view work (grids, box footprints) uses it; its 2-D
//! form is [`EgoPose2`].
//!
//! [`slerp_devkit`] is hand-written on purpose: it reproduces pyquaternion's `Quaternion.slerp`
//! (shortest arc by negating the *first* quaternion, normalised linear interpolation when the
//! dot product exceeds 0.9995), which nalgebra's slerp does not, so that interpolated boxes match
//! the devkit's `get_boxes` to 1e-6.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::error::DatasetError;
use crate::grid::EgoPose2;

/// A unit quaternion from a file's `[w, x, y, z]`, normalised; `None` if any component is not
/// finite or the norm is (almost) zero.
pub fn quaternion_from_wxyz(q_wxyz: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    if q_wxyz.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let q = Quaternion::new(q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3]);
    UnitQuaternion::try_new(q, 1e-12)
}

/// Like [`quaternion_from_wxyz`], with a typed error naming the table, record and field.
pub fn checked_quaternion(
    table: &'static str,
    token: &str,
    field: &'static str,
    q_wxyz: [f64; 4],
) -> Result<UnitQuaternion<f64>, DatasetError> {
    quaternion_from_wxyz(q_wxyz).ok_or_else(|| DatasetError::InvalidQuaternion {
        table,
        token: token.to_owned(),
        field,
        value: q_wxyz,
    })
}

/// A finite 3-vector, or a typed error naming the table, record and field.
pub fn checked_vector(
    table: &'static str,
    token: &str,
    field: &'static str,
    v: [f64; 3],
) -> Result<Vector3<f64>, DatasetError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(Vector3::new(v[0], v[1], v[2]))
    } else {
        Err(DatasetError::NonFinite {
            table,
            token: token.to_owned(),
            field,
            value: v,
        })
    }
}

/// The pose `parent_from_child` of a record with `translation` and `rotation` (`[w, x, y, z]`):
/// maps child-frame points to the parent frame, `p_parent = R p_child + t`.
pub fn checked_pose(
    table: &'static str,
    token: &str,
    translation: [f64; 3],
    rotation_wxyz: [f64; 4],
) -> Result<Isometry3<f64>, DatasetError> {
    let t = checked_vector(table, token, "translation", translation)?;
    let q = checked_quaternion(table, token, "rotation", rotation_wxyz)?;
    Ok(Isometry3::from_parts(Translation3::from(t), q))
}

/// Yaw (rad) of a rotation: the heading of its rotated x-axis,
/// `atan2(2(wz + xy), 1 − 2(y² + z²))`.
pub fn yaw_rad(q: &UnitQuaternion<f64>) -> f64 {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// The yaw-only rotation `[cos(ψ/2), 0, 0, sin(ψ/2)]`.
pub fn yaw_quaternion(yaw_rad: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
}

/// `global_from_flat`: the flat (yaw-only) ego frame of an ego pose, as a 3-D isometry
/// (translation `t_ep` including z, rotation about z only).
pub fn global_from_flat(global_from_ego: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        global_from_ego.translation,
        yaw_quaternion(yaw_rad(&global_from_ego.rotation)),
    )
}

/// The 2-D flat ego pose (world x, y of the ego origin and its yaw).
pub fn flat_pose(global_from_ego: &Isometry3<f64>) -> EgoPose2 {
    EgoPose2 {
        x_m: global_from_ego.translation.x,
        y_m: global_from_ego.translation.y,
        yaw_rad: yaw_rad(&global_from_ego.rotation),
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle_rad(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// Spherical linear interpolation with pyquaternion's semantics (the devkit's `get_boxes`):
/// `amount` clipped to [0, 1]; if `q0·q1 < 0` then `q0` is negated; if the dot product is above
/// 0.9995 the result is the normalised linear interpolation, else the great-arc slerp.
pub fn slerp_devkit(
    q0: &UnitQuaternion<f64>,
    q1: &UnitQuaternion<f64>,
    amount: f64,
) -> UnitQuaternion<f64> {
    let amount = amount.clamp(0.0, 1.0);
    let mut a = q0.into_inner().coords;
    let b = q1.into_inner().coords;
    let mut dot = a.dot(&b);
    if dot < 0.0 {
        a = -a;
        dot = -dot;
    }
    let coords = if dot > 0.9995 {
        a + (b - a) * amount
    } else {
        let theta_0 = dot.acos();
        let theta = theta_0 * amount;
        let s0 = theta.cos() - dot * theta.sin() / theta_0.sin();
        let s1 = theta.sin() / theta_0.sin();
        a * s0 + b * s1
    };
    UnitQuaternion::from_quaternion(Quaternion::from(coords))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI};

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Hand-derived: `[w,x,y,z] = [cos 45°, 0, 0, sin 45°]` is +90° about z, so it maps the
    /// x-axis to the y-axis (w-first order: reading it x-first would give a different rotation).
    #[test]
    fn w_first_quaternion() -> Result<(), DatasetError> {
        let q = checked_quaternion(
            "t",
            "k",
            "rotation",
            [FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2],
        )?;
        let v = q * Vector3::x();
        assert!(close(v.x, 0.0, 1e-12) && close(v.y, 1.0, 1e-12), "{v:?}");
        assert!(close(yaw_rad(&q), FRAC_PI_2, 1e-12));
        // [0, 1, 0, 0] (w-first) is 180° about x: y → −y, yaw 0.
        let q = checked_quaternion("t", "k", "rotation", [0.0, 1.0, 0.0, 0.0])?;
        let v = q * Vector3::y();
        assert!(close(v.y, -1.0, 1e-12));
        assert!(close(yaw_rad(&q), 0.0, 1e-12));
        Ok(())
    }

    #[test]
    fn nan_and_zero_quaternions_are_typed_errors() {
        for q in [
            [f64::NAN, 0.0, 0.0, 1.0],
            [0.0; 4],
            [1.0, f64::INFINITY, 0.0, 0.0],
        ] {
            match checked_quaternion("ego_pose", "tok1", "rotation", q) {
                Err(DatasetError::InvalidQuaternion {
                    table,
                    token,
                    field,
                    ..
                }) => {
                    assert_eq!(
                        (table, token.as_str(), field),
                        ("ego_pose", "tok1", "rotation")
                    );
                }
                other => panic!("expected InvalidQuaternion, got {other:?}"),
            }
        }
        assert!(matches!(
            checked_pose(
                "calibrated_sensor",
                "c",
                [0.0, f64::NAN, 0.0],
                [1.0, 0.0, 0.0, 0.0]
            ),
            Err(DatasetError::NonFinite {
                field: "translation",
                ..
            })
        ));
    }

    /// Non-unit quaternions are normalised (pyquaternion's rotation_matrix does the same).
    #[test]
    fn non_unit_is_normalised() -> Result<(), DatasetError> {
        let q = checked_quaternion("t", "k", "rotation", [2.0, 0.0, 0.0, 2.0])?;
        assert!(close(yaw_rad(&q), FRAC_PI_2, 1e-12));
        Ok(())
    }

    /// Hand-derived chain: radar mounted 3.4 m ahead, 0.5 m left, facing left (+90°); ego at
    /// (100, 200, 0) heading +90° (north-facing in a y-up world). A return 10 m ahead of the
    /// radar is at ego (3.4, 10.5) and at global (100 − 10.5, 200 + 3.4) = (89.5, 203.4).
    #[test]
    fn sensor_ego_global_chain() -> Result<(), DatasetError> {
        let h = [FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2];
        let ego_from_sensor = checked_pose("calibrated_sensor", "c", [3.4, 0.5, 0.0], h)?;
        let global_from_ego = checked_pose("ego_pose", "e", [100.0, 200.0, 0.0], h)?;
        let p_ego = ego_from_sensor * Point3::new(10.0, 0.0, 0.0);
        assert!(
            close(p_ego.x, 3.4, 1e-12) && close(p_ego.y, 10.5, 1e-12),
            "{p_ego:?}"
        );
        let p = global_from_ego * ego_from_sensor * Point3::new(10.0, 0.0, 0.0);
        assert!(close(p.x, 89.5, 1e-12) && close(p.y, 203.4, 1e-12), "{p:?}");
        // Inverse maps back.
        let back = (global_from_ego * ego_from_sensor).inverse() * p;
        assert!(close(back.x, 10.0, 1e-12) && close(back.y, 0.0, 1e-12));
        // Velocities are rotated, not translated: radial 2 m/s along the radar x-axis points
        // along global −x.
        let v = (global_from_ego * ego_from_sensor).rotation * Vector3::new(2.0, 0.0, 0.0);
        assert!(close(v.x, -2.0, 1e-12) && close(v.y, 0.0, 1e-12));
        Ok(())
    }

    /// Golden values computed with pyquaternion 0.9.9 (in `.venv`): for
    /// q = Quaternion(axis=[0,0,1], angle=0.7) * Quaternion(axis=[1,0,0], angle=0.05)
    /// (= [0.939079, 0.023482, 0.008572, 0.342791], yaw 0.7 with 0.05 rad roll),
    /// `q.rotate([1, 2, 3])` = [-0.425391, 2.057312, 3.096209], and the devkit's flat-frame
    /// transform (translate by −t, rotate by the yaw-only inverse) of global point
    /// (11, 22, 3.0) with t = (10, 20, 0) gives [2.053278, 0.885467, 3.0].
    #[test]
    fn flat_frame_against_pyquaternion() -> Result<(), DatasetError> {
        let q = yaw_quaternion(0.7) * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.05);
        let expected = [0.939079, 0.023482, 0.008572, 0.342791];
        for (a, b) in [q.w, q.i, q.j, q.k].iter().zip(expected) {
            assert!(close(*a, b, 1e-6), "{q:?}");
        }
        assert!(close(yaw_rad(&q), 0.7, 1e-12));
        let r = q * Vector3::new(1.0, 2.0, 3.0);
        for (a, b) in [r.x, r.y, r.z].iter().zip([-0.425391, 2.057312, 3.096209]) {
            assert!(close(*a, b, 1e-6), "{r:?}");
        }
        let global_from_ego = Isometry3::from_parts(Translation3::new(10.0, 20.0, 0.0), q);
        let flat = global_from_flat(&global_from_ego);
        let p = flat.inverse() * Point3::new(11.0, 22.0, 3.0);
        for (a, b) in [p.x, p.y, p.z].iter().zip([2.053278, 0.885467, 3.0]) {
            assert!(close(*a, b, 1e-6), "{p:?}");
        }
        let pose = flat_pose(&global_from_ego);
        let xy = pose.ego_from_world(11.0, 22.0);
        assert!(close(xy[0], 2.053278, 1e-6) && close(xy[1], 0.885467, 1e-6));
        Ok(())
    }

    /// Golden values computed with pyquaternion 0.9.9 `Quaternion.slerp`:
    /// q0 = yaw 0.1, q1 = yaw 2.0, amount 0.3 → [0.944410, 0, 0, 0.328769] (yaw 0.67);
    /// q0 = yaw 0.1, q1 = −(yaw 0.11), amount 0.5 → q0 is negated, nlerp branch:
    /// [-0.998622, 0, 0, -0.052476]; q0 = yaw −3.0, q1 = yaw 3.0, amount 0.5 → [0, 0, 0, 1] (shortest arc, through yaw π).
    #[test]
    fn slerp_matches_pyquaternion() {
        let q = slerp_devkit(&yaw_quaternion(0.1), &yaw_quaternion(2.0), 0.3);
        for (a, b) in [q.w, q.i, q.j, q.k]
            .iter()
            .zip([0.944410, 0.0, 0.0, 0.328769])
        {
            assert!(close(*a, b, 1e-6), "{q:?}");
        }
        let q1 = UnitQuaternion::new_unchecked(-yaw_quaternion(0.11).into_inner());
        let q = slerp_devkit(&yaw_quaternion(0.1), &q1, 0.5);
        for (a, b) in [q.w, q.i, q.j, q.k]
            .iter()
            .zip([-0.998622, 0.0, 0.0, -0.052476])
        {
            assert!(close(*a, b, 1e-6), "{q:?}");
        }
        let q = slerp_devkit(&yaw_quaternion(-3.0), &yaw_quaternion(3.0), 0.5);
        for (a, b) in [q.w, q.i, q.j, q.k].iter().zip([0.0, 0.0, 0.0, 1.0]) {
            assert!(close(*a, b, 1e-6), "{q:?}");
        }
        assert!(close(wrap_angle_rad(yaw_rad(&q)).abs(), PI, 1e-9), "{q:?}");
    }

    #[test]
    fn wrap() {
        assert!(close(wrap_angle_rad(3.0 * PI), PI, 1e-12));
        assert!(close(wrap_angle_rad(-FRAC_PI_2), -FRAC_PI_2, 1e-12));
        assert!(close(wrap_angle_rad(2.0 * PI + 0.1), 0.1, 1e-12));
    }
}
