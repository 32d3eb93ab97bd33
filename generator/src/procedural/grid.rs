//! Geometry kernels of the procedural parts: point grids to triangles, smooth normals by welded
//! positions, the generalised sweep (lathe and extrusion in one) and placement by an affine map.

use std::collections::HashMap;

use glam::{Affine3A, Mat3, Vec2, Vec3};

use super::profile::Runs;
use crate::mesh::TriMesh;

/// Integer key under which bit-identical positions (and ±0) weld.
pub(crate) fn weld_key(p: Vec3) -> [i64; 3] {
    (p * 1048576.0).round().to_array().map(|x| x as i64)
}

/// Triangulates a grid of points (`rows[j][i]`, UV `(us[i], vs[j])`), front side along ∂i × ∂j.
/// Triangles collapsed at a pole (two equal corners) are left out. Normals are not set.
pub(crate) fn grid(rows: &[Vec<Vec3>], us: &[f32], vs: &[f32]) -> TriMesh {
    let cols = us.len();
    let mut m = TriMesh::default();
    for (row, &v) in rows.iter().zip(vs) {
        m.positions.extend(row);
        m.uvs.extend(us.iter().map(|&u| Vec2::new(u, v)));
    }
    for j in 0..rows.len().saturating_sub(1) {
        for i in 0..cols.saturating_sub(1) {
            let id = |di: usize, dj: usize| ((j + dj) * cols + i + di) as u32;
            let (a, b, c, d) = (id(0, 0), id(1, 0), id(1, 1), id(0, 1));
            for t in [[a, b, c], [a, c, d]] {
                let [p, q, r] = t.map(|k| m.positions[k as usize]);
                if p != q && q != r && r != p {
                    m.triangles.push(t);
                }
            }
        }
    }
    m.slots = vec![0; m.triangles.len()];
    m
}

/// Sets area-weighted smooth normals, welding coincident positions (seams and poles) first.
pub(crate) fn smoothed(mut m: TriMesh) -> TriMesh {
    let keys: Vec<[i64; 3]> = m.positions.iter().map(|&p| weld_key(p)).collect();
    let mut sum: HashMap<[i64; 3], Vec3> = HashMap::new();
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.positions[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            *sum.entry(keys[i as usize]).or_default() += n;
        }
    }
    m.normals = keys.iter().map(|k| sum.get(k).copied().unwrap_or_default().normalize_or(Vec3::Y)).collect();
    m
}

/// Concatenates pieces into one mesh (material slots untouched: pieces carry none).
pub(crate) fn merge(pieces: impl IntoIterator<Item = TriMesh>) -> TriMesh {
    let mut m = TriMesh::default();
    for p in pieces {
        m.append(p);
    }
    m
}

/// Arc-length parameter in [0, 1] of every point of `runs`, continuous across runs.
pub(crate) fn arc_params(runs: &[Vec<Vec2>]) -> Vec<Vec<f32>> {
    let mut s = 0.0;
    let mut out: Vec<Vec<f32>> = runs
        .iter()
        .map(|run| {
            let mut params = vec![s];
            for w in run.windows(2) {
                s += w[0].distance(w[1]);
                params.push(s);
            }
            params
        })
        .collect();
    let total = if s > 0.0 { s } else { 1.0 };
    out.iter_mut().flatten().for_each(|x| *x /= total);
    out
}

/// Outline point `o` (in the xz plane, y of the outline mapped to −z) scaled by profile point
/// `q = (scale, height)`; scale 0 is the axis point, exact so that poles collapse.
pub(crate) fn sweep_point(o: Vec2, q: Vec2) -> Vec3 {
    if q.x == 0.0 { Vec3::new(0.0, q.y, 0.0) } else { Vec3::new(q.x * o.x, q.y, -q.x * o.y) }
}

/// Generalised surface of revolution: every profile point scales the whole outline at its height.
/// A circle outline gives a lathe, a profile of scale 1 along its side an extrusion. Each (profile
/// run × outline run) is one smooth patch; a counter-clockwise outline and a profile running
/// counter-clockwise around the solid's (scale, height) section give outward normals.
pub(crate) fn sweep(outline: &Runs, profile: &Runs) -> TriMesh {
    let (us, vs) = (arc_params(outline), arc_params(profile));
    let mut pieces = Vec::new();
    for (prun, v) in profile.iter().zip(&vs) {
        for (orun, u) in outline.iter().zip(&us) {
            let rows: Vec<Vec<Vec3>> =
                prun.iter().map(|&q| orun.iter().map(|&o| sweep_point(o, q)).collect()).collect();
            pieces.push(smoothed(grid(&rows, u, v)));
        }
    }
    merge(pieces)
}

/// Applies `t` to a mesh: points directly, normals by the inverse transpose, and mirrors (negative
/// determinant) flip the winding so that faces stay outward.
pub(crate) fn transformed(mut m: TriMesh, t: Affine3A) -> TriMesh {
    let normal_matrix = Mat3::from(t.matrix3).inverse().transpose();
    m.positions.iter_mut().for_each(|p| *p = t.transform_point3(*p));
    m.normals.iter_mut().for_each(|n| *n = (normal_matrix * *n).normalize_or(Vec3::Y));
    if t.matrix3.determinant() < 0.0 {
        m.triangles.iter_mut().for_each(|tri| tri.swap(1, 2));
    }
    m
}
