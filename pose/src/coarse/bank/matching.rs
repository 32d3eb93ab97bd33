//! A query against the template bank: the query's zoom crop at the initial translation, turned in
//! the image plane by each of `rolls` angles, is compared with every template after moving the
//! template's silhouette centroid onto the query's (whole pixels) and its median depth onto the
//! query's. The cost is the depth error over the overlap (capped) plus the capped cost of each pixel
//! on one silhouette only, over the union. A template seen at roll ρ and shifted by δ is the pose
//! whose rotation is the template's turned by ρ about the viewing axis and then towards the object's
//! direction, at the translation of the shifted template origin.

use glam::{Quat, Vec2, Vec3};
use latentfusion_core::rotation::angular_distance;
use latentfusion_core::{Rigid, Viewport};
use latentfusion_trainer::data::{DEPTH_EPS, DEPTH_RADIUS};
use rayon::prelude::*;

use super::TemplateBank;
use crate::coarse::init::lower_median;
use crate::query::Query;

/// The depth error of a pixel counts at most this much (normalised depth units, 0.25 diameters); a
/// pixel on one silhouette only costs it.
const CAP: f32 = 0.5;

/// A template at one roll and its cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BankMatch {
    /// The pose it stands for (object units, the query's camera).
    pub pose: Rigid,
    /// The matching cost in [0, 1] (lower is better).
    pub cost: f32,
    /// Index of the template.
    pub template: usize,
    /// Index of the roll: 2π · roll / rolls.
    pub roll: usize,
}

/// The query's zoom crop at the initial translation: normalised depth around t₀ on its mask.
pub struct QueryCrop<'a> {
    query: &'a Query,
    t0: Vec3,
    size: usize,
    viewport: Viewport,
    median: f32,
}

impl<'a> QueryCrop<'a> {
    /// The `size`² zoom crop (zoom distance `camera_dist`) of `query` around `t0`.
    pub fn new(query: &'a Query, t0: Vec3, size: usize, camera_dist: f32) -> QueryCrop<'a> {
        let viewport = Viewport::zoom(&query.intrinsics, t0, size as u32, camera_dist);
        let mut crop = QueryCrop { query, t0, size, viewport, median: 0.0 };
        let known: Vec<f32> = crop.turned(0.0).depth.into_iter().flatten().filter(|d| !d.is_nan()).collect();
        crop.median = lower_median(known).unwrap_or(0.0);
        crop
    }

    /// The crop in full-frame pixels.
    pub fn viewport(&self) -> Viewport {
        self.viewport
    }

    /// The matching cost of a render into this crop (normalised depth `depth` and silhouette `mask`,
    /// row-major): what [`TemplateBank::best_matches`] computes for every template and roll.
    pub fn cost(&self, depth: &[f32], mask: &[bool]) -> f32 {
        cost(&Silhouette::new(depth, mask, self.size), &self.turned(0.0), self.median, self.size).0
    }

    /// The crop turned by −ρ (what the template turned by ρ is compared with): crop pixel x samples
    /// the query at crop position c + rot_ρ(x − c), nearest; d_n (NaN on the mask without depth),
    /// None off the mask.
    fn turned(&self, rho: f32) -> Turned {
        let s = self.size;
        let (sin, cos) = rho.sin_cos();
        let c = 0.5 * s as f32;
        let step = self.viewport.width() / s as f32;
        let (w, h) = self.query.mask.dimensions();
        let depth: Vec<Option<f32>> = (0..s * s)
            .map(|i| {
                let d = Vec2::new((i % s) as f32 + 0.5 - c, (i / s) as f32 + 0.5 - c);
                let p = Vec2::new(c + cos * d.x - sin * d.y, c + sin * d.x + cos * d.y);
                let (x, y) = ((self.viewport.x0 + p.x * step).floor(), (self.viewport.y0 + p.y * step).floor());
                let inside = x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h;
                let (x, y) = (x as u32, y as u32);
                (inside && self.query.on_mask(x, y)).then(|| {
                    let z = self.query.depth_at(x, y);
                    if z > 0.0 { (z - self.t0.z) / (DEPTH_RADIUS + DEPTH_EPS) } else { f32::NAN }
                })
            })
            .collect();
        let on = |i: &usize| depth[*i].is_some();
        let centroid = centroid((0..s * s).filter(on).map(|i| ((i % s) as i32, (i / s) as i32)));
        Turned { count: (0..s * s).filter(on).count(), centroid, depth }
    }
}

/// A template's silhouette as a list of (x, y, d_n), its centroid and median depth.
struct Silhouette {
    pixels: Vec<(i32, i32, f32)>,
    centroid: Vec2,
    median: f32,
}

impl Silhouette {
    fn new(depth: &[f32], mask: &[bool], size: usize) -> Silhouette {
        let pixels: Vec<(i32, i32, f32)> =
            (0..size * size).filter(|&i| mask[i]).map(|i| ((i % size) as i32, (i / size) as i32, depth[i])).collect();
        let centroid = centroid(pixels.iter().map(|&(x, y, _)| (x, y)));
        let median = lower_median(pixels.iter().map(|p| p.2).collect()).unwrap_or(0.0);
        Silhouette { pixels, centroid, median }
    }
}

/// The mean pixel centre of `pixels` (NaN when there is none).
fn centroid(pixels: impl Iterator<Item = (i32, i32)>) -> Vec2 {
    let (mut sum, mut n) = (Vec2::ZERO, 0);
    for (x, y) in pixels {
        sum += Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        n += 1;
    }
    if n == 0 { Vec2::NAN } else { sum / n as f32 }
}

/// A query crop turned by one roll, with its silhouette's size and centroid.
struct Turned {
    depth: Vec<Option<f32>>,
    count: usize,
    centroid: Vec2,
}

/// The cost of `template` against `turned` after the centroid and median alignment, and the shift δ
/// (whole pixels) that maps template pixels onto the turned query's.
fn cost(template: &Silhouette, turned: &Turned, median: f32, size: usize) -> (f32, Vec2) {
    let shift = (turned.centroid - template.centroid).round();
    if !shift.is_finite() {
        return (1.0, Vec2::ZERO);
    }
    let (dx, dy) = (shift.x as i32, shift.y as i32);
    let offset = median - template.median;
    let (mut both, mut error) = (0usize, 0.0f32);
    for &(x, y, d) in &template.pixels {
        let (qx, qy) = (x + dx, y + dy);
        if qx < 0 || qy < 0 || qx >= size as i32 || qy >= size as i32 {
            continue;
        }
        if let Some(q) = turned.depth[qy as usize * size + qx as usize] {
            both += 1;
            if !q.is_nan() {
                error += (q - d - offset).abs().min(CAP);
            }
        }
    }
    let union = template.pixels.len() + turned.count - both;
    let only_one = union - both;
    ((error + CAP * only_one as f32) / (CAP * union.max(1) as f32), shift)
}

impl TemplateBank {
    /// The best `count` matches of `query`, at least `separation` radians apart in rotation, best
    /// first, each template tried at `rolls` in-plane turns; `t0` is the initial translation.
    pub fn best_matches(&self, query: &Query, t0: Vec3, rolls: usize, count: usize, separation: f32) -> Vec<BankMatch> {
        let crop = QueryCrop::new(query, t0, self.size, self.camera_dist);
        let turned: Vec<Turned> =
            (0..rolls).map(|k| crop.turned(std::f32::consts::TAU * k as f32 / rolls as f32)).collect();
        let silhouettes: Vec<Silhouette> = (0..self.len())
            .into_par_iter()
            .map(|v| {
                let (depth, mask) = self.template(v);
                Silhouette::new(depth, mask, self.size)
            })
            .collect();
        let mut scored: Vec<(f32, usize, usize, Vec2)> = silhouettes
            .par_iter()
            .enumerate()
            .flat_map_iter(|(v, template)| {
                turned.iter().enumerate().map(move |(k, q)| {
                    let (c, shift) = cost(template, q, crop.median, self.size);
                    (c, v, k, shift)
                })
            })
            .collect();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut best: Vec<BankMatch> = Vec::with_capacity(count);
        for (cost, v, k, shift) in scored {
            if best.len() == count {
                break;
            }
            let offset = crop.median - silhouettes[v].median;
            let pose = self.pose(&crop, query, t0, (v, k, rolls), shift, offset);
            if best.iter().all(|b| angular_distance(b.pose.quat(), pose.quat()) >= separation) {
                best.push(BankMatch { pose, cost, template: v, roll: k });
            }
        }
        best
    }

    /// The pose of template `v` at roll `k` of `rolls`, shifted by `shift` (turned-crop pixels) with
    /// depth offset `offset` (normalised depth).
    fn pose(
        &self,
        crop: &QueryCrop,
        query: &Query,
        t0: Vec3,
        (v, k, rolls): (usize, usize, usize),
        shift: Vec2,
        offset: f32,
    ) -> Rigid {
        let rho = std::f32::consts::TAU * k as f32 / rolls as f32;
        let (sin, cos) = rho.sin_cos();
        // The template's origin sits at the crop centre; shifted by δ in the turned crop it is at
        // c + rot_ρ(δ) in the query's crop.
        let moved = Vec2::new(cos * shift.x - sin * shift.y, sin * shift.x + cos * shift.y);
        let step = crop.viewport.width() / crop.size as f32;
        let centre =
            Vec2::new(0.5 * (crop.viewport.x0 + crop.viewport.x1), 0.5 * (crop.viewport.y0 + crop.viewport.y1));
        let z = t0.z + offset * (DEPTH_RADIUS + DEPTH_EPS);
        let t = query.intrinsics.unproject(centre + moved * step, z);
        Rigid::from_quat(self.rotation(v, k, rolls, t), t)
    }

    /// The object-to-camera rotation of template `v` at roll `k` of `rolls` for an object centre at
    /// `t`: the template's, turned by 2πk/rolls about the viewing axis, then by the smallest rotation
    /// that takes the optical axis to the direction of `t`.
    pub fn rotation(&self, v: usize, k: usize, rolls: usize, t: Vec3) -> Quat {
        let rho = std::f32::consts::TAU * k as f32 / rolls as f32;
        let towards = Quat::from_rotation_arc(Vec3::Z, t.normalize());
        towards * Quat::from_rotation_z(rho) * self.rotations[v]
    }
}
