//! Primary visibility by rasterisation: for every pixel centre of the object's projected box, the
//! nearest triangle, its z-depth and barycentrics, i.e. the closest hit of the pixel-centre camera
//! ray that [`super::accel::Accel::intersect`] would find, without tracing it.
//!
//! Half-space rasterisation in homogeneous 2D (Olano & Greer 1997, "Triangle Scan Conversion using
//! 2D Homogeneous Coordinates"): with the camera at the origin and d = ((x − cx)/fx, (y − cy)/fy, 1)
//! the pixel-centre ray, the edge function of the edge from P to Q is E(d) = d·(P × Q). It is linear
//! in the pixel position, positive on the triangle's side of the edge, and E_i / ΣE are the
//! perspective-correct barycentrics, so no clipping, perspective division or 1/w interpolation is
//! needed. The z-depth is that of the triangle's plane, z = det / (d·n) with n = (v1 − v0) × (v2 − v0)
//! and det = v0·n (Cramer's rule on P = t·d, which is what the ray tracer solves). ΣE equals d·n, but
//! for a small triangle far away each E_i cancels (terms ~ distance × edge, value ~ edge²), so
//! depth is taken from n, whose terms do not cancel.
//!
//! Watertight: an edge shared by two triangles is computed once per triangle from the same two
//! points in a canonical order, so the neighbours' edge functions are exact negatives and every pixel
//! centre on the edge goes to exactly one of them, by the top-left rule (ties go to the side whose
//! interior lies right of, or below, the edge). Triangles are two-sided, as in the ray tracer.
//!
//! The projected box is cut into tiles of [`TILE_W`] x [`TILE_H`] pixels; triangles are binned to the
//! tiles their pixel box touches, and a tile's triangles are z-tested in mesh order, so ties go to the
//! lower triangle index and the result does not depend on threads.

use glam::{Vec2, Vec3};
use latentfusion_core::Camera;
use rayon::prelude::*;

use super::accel::Hit;
use super::grid::Bins;
use crate::mesh::TriMesh;

/// Tile width in pixels.
pub const TILE_W: usize = 32;
/// Tile height in pixels: a band of tiles is this many image rows.
pub const TILE_H: usize = 8;

/// Below this camera-frame z a vertex counts as behind the camera: the view is ray traced.
const MIN_Z: f32 = 1e-6;

/// One triangle, set up for one view.
struct Setup {
    /// Edge functions (coefficients of d = (X, Y, 1)) of the edges opposite v0, v1 and v2, oriented
    /// so that the triangle's interior is positive.
    edges: [Vec3; 3],
    /// Whether a pixel centre exactly on that edge belongs to this triangle (top-left rule).
    ties: [bool; 3],
    /// Normal n = (v1 − v0) × (v2 − v0) of the oriented triangle, camera frame.
    normal: Vec3,
    /// det = v0·n, positive: z = det / (d·n).
    det: f32,
    /// Covered pixel-centre box relative to the raster's rectangle, [x0, y0, x1, y1).
    bbox: [u32; 4],
    /// Index of the triangle in the mesh.
    triangle: u32,
}

impl Setup {
    /// The three edge function values at d = (x, y, 1), with the row term `c.y·y + c.z` given.
    #[inline(always)]
    fn eval(&self, x: f32, rows: &[f32; 3]) -> [f32; 3] {
        [0, 1, 2].map(|i| self.edges[i].x * x + rows[i])
    }

    #[inline(always)]
    fn rows(&self, y: f32) -> [f32; 3] {
        [0, 1, 2].map(|i| self.edges[i].y * y + self.edges[i].z)
    }

    #[inline(always)]
    fn inside(&self, e: &[f32; 3]) -> bool {
        (0..3).all(|i| e[i] > 0.0 || (e[i] == 0.0 && self.ties[i]))
    }
}

/// Primary visibility of one view over a pixel rectangle.
pub struct Raster {
    /// [x0, y0, x1, y1) in image pixels.
    rect: [usize; 4],
    /// X = (x + ½ − cx)/fx of each column of the rectangle.
    xs: Vec<f32>,
    /// Y = (y + ½ − cy)/fy of each row of the rectangle.
    ys: Vec<f32>,
    tris: Vec<Setup>,
    tiles_x: usize,
    /// Indices into `tris` by tile, ascending within a tile.
    tiles: Bins,
}

impl Raster {
    /// Sets up `mesh` seen by `camera` over the pixel rectangle `rect` = [x0, y0, x1, y1); None when a
    /// vertex lies on or behind the camera plane (the view is then ray traced).
    pub fn new(mesh: &TriMesh, camera: &Camera, rect: [usize; 4]) -> Option<Raster> {
        let pose = camera.camera_from_object;
        let verts: Vec<Vec3> = mesh.positions.par_iter().map(|&p| pose.point(p)).collect();
        if !verts.iter().all(|v| v.z > MIN_Z) {
            return None;
        }
        let k = camera.intrinsics;
        let [x0, y0, x1, y1] = rect;
        let (w, h) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
        let xs = (x0..x1).map(|x| (x as f32 + 0.5 - k.cx) / k.fx).collect();
        let ys = (y0..y1).map(|y| (y as f32 + 0.5 - k.cy) / k.fy).collect();
        let screen: Vec<Vec2> = verts.par_iter().map(|&v| k.project(v) - Vec2::new(x0 as f32, y0 as f32)).collect();
        let tris: Vec<Setup> = (0..mesh.triangles.len() as u32)
            .into_par_iter()
            .filter_map(|t| setup(mesh.triangles[t as usize], t, &verts, &screen, [w, h]))
            .collect();
        let tiles_x = w.div_ceil(TILE_W);
        let tile_boxes: Vec<[u32; 4]> = tris
            .iter()
            .map(|s| {
                let [x0, y0, x1, y1] = s.bbox;
                let t = [TILE_W as u32, TILE_H as u32];
                [x0 / t[0], y0 / t[1], (x1 - 1) / t[0] + 1, (y1 - 1) / t[1] + 1]
            })
            .collect();
        let tiles = Bins::new(tiles_x, h.div_ceil(TILE_H), &tile_boxes);
        Some(Raster { rect, xs, ys, tris, tiles_x, tiles })
    }

    /// Number of bands of [`TILE_H`] rows.
    pub fn bands(&self) -> usize {
        self.ys.len().div_ceil(TILE_H)
    }

    /// The nearest hit at each pixel of band `band` (rows y0 + band·TILE_H onwards, at most TILE_H
    /// of them), row-major with the rectangle's width; `out` must hold rows × width entries.
    pub fn band(&self, band: usize, out: &mut [Option<Hit>]) {
        let w = self.xs.len();
        let rows = (self.ys.len() - band * TILE_H).min(TILE_H);
        debug_assert_eq!(out.len(), rows * w);
        for tx in 0..self.tiles_x {
            let tile = band * self.tiles_x + tx;
            let cols = (w - tx * TILE_W).min(TILE_W);
            let mut depth = [f32::INFINITY; TILE_W * TILE_H];
            let mut ids = [u32::MAX; TILE_W * TILE_H];
            let origin = [tx * TILE_W, band * TILE_H];
            for &i in self.tiles.cell(tile) {
                self.draw(i, origin, [cols, rows], &mut depth, &mut ids);
            }
            for r in 0..rows {
                for c in 0..cols {
                    let j = r * TILE_W + c;
                    out[r * w + origin[0] + c] =
                        (ids[j] != u32::MAX).then(|| self.hit(ids[j], origin[0] + c, origin[1] + r, depth[j]));
                }
            }
        }
    }

    /// z-tests triangle `i` over its pixels inside the tile at `origin` of `size` pixels.
    #[inline]
    fn draw(&self, i: u32, origin: [usize; 2], size: [usize; 2], depth: &mut [f32], ids: &mut [u32]) {
        let s = &self.tris[i as usize];
        let [bx0, by0, bx1, by1] = s.bbox.map(|v| v as usize);
        let (cx0, cx1) = (bx0.max(origin[0]), bx1.min(origin[0] + size[0]));
        let (cy0, cy1) = (by0.max(origin[1]), by1.min(origin[1] + size[1]));
        for y in cy0..cy1 {
            let rows = s.rows(self.ys[y]);
            let rows_n = s.normal.y * self.ys[y] + s.normal.z;
            let line = (y - origin[1]) * TILE_W;
            for x in cx0..cx1 {
                let e = s.eval(self.xs[x], &rows);
                if !s.inside(&e) {
                    continue;
                }
                let z = s.det / (s.normal.x * self.xs[x] + rows_n);
                let j = line + x - origin[0];
                if z < depth[j] {
                    depth[j] = z;
                    ids[j] = i;
                }
            }
        }
    }

    /// The hit of triangle `i` at rectangle pixel (x, y) with z-depth `z`.
    #[inline]
    fn hit(&self, i: u32, x: usize, y: usize, z: f32) -> Hit {
        let s = &self.tris[i as usize];
        let e = s.eval(self.xs[x], &s.rows(self.ys[y]));
        let sum = e[0] + e[1] + e[2];
        Hit { triangle: s.triangle, t: z, bary: Vec2::new(e[1], e[2]) / sum }
    }

    /// The rectangle [x0, y0, x1, y1) this raster covers.
    pub fn rect(&self) -> [usize; 4] {
        self.rect
    }
}

/// The edge function of the edge from `p` to `q`: coefficients c with E(d) = d·c = d·(p × q),
/// computed as a × (b − a) from the lexicographically smaller point a, so that the edge's other
/// triangle gets exactly −c.
#[inline]
fn edge(p: Vec3, q: Vec3) -> Vec3 {
    if p.to_array() <= q.to_array() { p.cross(q - p) } else { -q.cross(p - q) }
}

/// Top-left rule: a pixel centre on the edge belongs to the side the edge function's gradient
/// (c.x/fx, c.y/fy) points to when that is +x, or +y for a horizontal edge.
#[inline]
fn tie(c: Vec3) -> bool {
    c.x > 0.0 || (c.x == 0.0 && c.y > 0.0)
}

/// Pixel-centre index range [lo, hi) of the projected span [a, b] inside [0, n): centres i + ½.
#[inline]
fn centres(a: f32, b: f32, n: usize) -> (u32, u32) {
    // The edge functions decide coverage; the 1e-3 px margin only absorbs rounding of the projection.
    let lo = (a - 0.5 - 1e-3).ceil().max(0.0);
    let hi = (b - 0.5 + 1e-3).floor() + 1.0;
    (lo.min(n as f32) as u32, hi.clamp(0.0, n as f32) as u32)
}

/// Sets up triangle `t` (vertex indices `tri`), None when it covers no pixel centre of the
/// rectangle of `size` or is seen edge-on.
fn setup(tri: [u32; 3], t: u32, verts: &[Vec3], screen: &[Vec2], size: [usize; 2]) -> Option<Setup> {
    let [s0, s1, s2] = tri.map(|i| screen[i as usize]);
    let (lo, hi) = (s0.min(s1).min(s2), s0.max(s1).max(s2));
    let (x0, x1) = centres(lo.x, hi.x, size[0]);
    let (y0, y1) = centres(lo.y, hi.y, size[1]);
    if x0 >= x1 || y0 >= y1 {
        return None;
    }
    let [v0, v1, v2] = tri.map(|i| verts[i as usize]);
    let normal = (v1 - v0).cross(v2 - v0);
    let det = v0.dot(normal);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let sign = det.signum();
    let edges = [edge(v1, v2), edge(v2, v0), edge(v0, v1)].map(|c| c * sign);
    let (normal, det) = (normal * sign, det * sign);
    Some(Setup { edges, ties: edges.map(tie), normal, det, bbox: [x0, y0, x1, y1], triangle: t })
}

/// How many triangles claim each pixel centre of the whole image (tests of the fill rule).
#[cfg(test)]
pub(super) fn coverage_counts(mesh: &TriMesh, camera: &Camera) -> Vec<u32> {
    let k = camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let raster = Raster::new(mesh, camera, [0, 0, w, h]).expect("mesh in front of the camera");
    let mut counts = vec![0; w * h];
    for s in &raster.tris {
        let [x0, y0, x1, y1] = s.bbox.map(|v| v as usize);
        for y in y0..y1 {
            for x in x0..x1 {
                counts[y * w + x] += s.inside(&s.eval(raster.xs[x], &s.rows(raster.ys[y]))) as u32;
            }
        }
    }
    counts
}
