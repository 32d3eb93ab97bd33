//! Object symmetries as BOP's `models_info.json` lists them, and their discretised set S
//! (bop_toolkit `misc.get_symmetry_transformations` with `max_sym_disc_step` = 0.01).

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

/// A continuous rotational symmetry: any rotation about `axis` through `offset` (mm in BOP files).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContinuousSymmetry {
    /// Rotation axis (not necessarily unit length in the files).
    pub axis: [f64; 3],
    /// A point on the axis.
    pub offset: [f64; 3],
}

/// BOP's `max_sym_disc_step`: the farthest vertex moves at most this fraction of the diameter between
/// consecutive rotations of a discretised continuous symmetry.
pub const MAX_SYM_DISC_STEP: f64 = 0.01;

/// A symmetry of the object frame, x ↦ R_S x + t_S.
pub type SymmetryTransform = (DMat3, DVec3);

/// The 4x4 row-major matrix of a `symmetries_discrete` entry as (R, t).
fn discrete_transform(m: &[f64; 16]) -> SymmetryTransform {
    let rows = [DVec3::new(m[0], m[1], m[2]), DVec3::new(m[4], m[5], m[6]), DVec3::new(m[8], m[9], m[10])];
    (DMat3::from_cols(rows[0], rows[1], rows[2]).transpose(), DVec3::new(m[3], m[7], m[11]))
}

/// The ceil(π / step) rotations by multiples of 2π / count about the axis of `sym` (the identity
/// first), each as (R, offset − R·offset).
fn continuous_transforms(sym: &ContinuousSymmetry) -> impl Iterator<Item = SymmetryTransform> {
    let count = (std::f64::consts::PI / MAX_SYM_DISC_STEP).ceil() as usize;
    let step = std::f64::consts::TAU / count as f64;
    let axis = DVec3::from_array(sym.axis).normalize();
    let offset = DVec3::from_array(sym.offset);
    (0..count).map(move |i| {
        let r = DMat3::from_axis_angle(axis, i as f64 * step);
        (r, offset - r * offset)
    })
}

/// The symmetry set S as bop_toolkit builds it: the identity and every discrete entry; if there are
/// continuous symmetries, every product (R_c R_d, R_c t_d + t_c) of such a discrete transform with one of
/// the discretised rotations of any continuous symmetry (315 each, the identity included).
///
/// Translations keep the units of the inputs (mm in BOP files): scale them with the points.
/// A zero `axis` yields NaN transforms, so readers must reject it.
pub fn symmetry_transforms(discrete: &[[f64; 16]], continuous: &[ContinuousSymmetry]) -> Vec<SymmetryTransform> {
    let disc: Vec<SymmetryTransform> =
        std::iter::once((DMat3::IDENTITY, DVec3::ZERO)).chain(discrete.iter().map(discrete_transform)).collect();
    let cont: Vec<SymmetryTransform> = continuous.iter().flat_map(continuous_transforms).collect();
    if cont.is_empty() {
        return disc;
    }
    disc.iter().flat_map(|&(rd, td)| cont.iter().map(move |&(rc, tc)| (rc * rd, rc * td + tc))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const FLIP_X: [f64; 16] = [1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 2.0, 0.0, 0.0, -1.0, 3.0, 0.0, 0.0, 0.0, 1.0];
    const Z_AXIS: ContinuousSymmetry = ContinuousSymmetry { axis: [0.0, 0.0, 5.0], offset: [1.0, 2.0, 0.0] };

    fn is_identity(s: &SymmetryTransform) -> bool {
        s.0.abs_diff_eq(DMat3::IDENTITY, 1e-15) && s.1.abs_diff_eq(DVec3::ZERO, 1e-15)
    }

    #[test]
    fn counts_and_identity_as_bop() {
        assert_eq!(symmetry_transforms(&[], &[]).len(), 1);
        assert_eq!(symmetry_transforms(&[FLIP_X], &[]).len(), 2);
        let cont = symmetry_transforms(&[], &[Z_AXIS]);
        assert_eq!(cont.len(), 315);
        assert_eq!(symmetry_transforms(&[FLIP_X], &[Z_AXIS]).len(), 630);
        assert_eq!(symmetry_transforms(&[], &[Z_AXIS, Z_AXIS]).len(), 630);
        assert!(is_identity(&symmetry_transforms(&[FLIP_X], &[Z_AXIS])[0]));
        assert_eq!(cont.iter().filter(|s| is_identity(s)).count(), 1);
    }

    #[test]
    fn discrete_entry_is_row_major() {
        let (r, t) = symmetry_transforms(&[FLIP_X], &[])[1];
        assert_eq!(r * DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.0, -1.0, -1.0));
        assert_eq!(r * DVec3::Y, -DVec3::Y);
        assert_eq!(t, DVec3::new(0.0, 2.0, 3.0));
    }

    #[test]
    fn continuous_rotations_step_by_2pi_over_315_about_the_offset_axis() {
        let cont = symmetry_transforms(&[], &[Z_AXIS]);
        let (r, t) = cont[1];
        let step = std::f64::consts::TAU / 315.0;
        assert!((r * DVec3::X).abs_diff_eq(DVec3::new(step.cos(), step.sin(), 0.0), 1e-12));
        let offset = DVec3::from_array(Z_AXIS.offset);
        for (r, t) in &cont {
            assert!((*r * offset + *t).abs_diff_eq(offset, 1e-12)); // points on the axis stay put
            assert!((*r * DVec3::Z).abs_diff_eq(DVec3::Z, 1e-12));
        }
        assert!(!t.abs_diff_eq(DVec3::ZERO, 1e-3));
    }

    #[test]
    fn products_compose_continuous_after_discrete() {
        let all = symmetry_transforms(&[FLIP_X], &[Z_AXIS]);
        let (rd, td) = symmetry_transforms(&[FLIP_X], &[])[1];
        let (rc, tc) = symmetry_transforms(&[], &[Z_AXIS])[7];
        let (r, t) = all[315 + 7];
        let x = DVec3::new(0.3, -0.2, 0.5);
        assert!((r * x + t).abs_diff_eq(rc * (rd * x + td) + tc, 1e-12));
    }
}
