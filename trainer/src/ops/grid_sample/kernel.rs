//! The Flex kernel of [`grid_sample_3d`](super::grid_sample_3d): the eight corner offsets and
//! trilinear weights of every grid point are computed once ([`Taps`]) and shared by the forward, the
//! input gradient and the grid gradient, instead of Burn's autodiff over ~30 index and gather ops.
//! The arithmetic is the composed op's, in the same order (weights `(wz·wy)·wx`, corners summed
//! (dz, dy, dx) in order, the input gradient scattered corner by corner), so both give the same
//! values.

use rayon::prelude::*;

/// The taps of every grid point of a batch.
#[derive(Debug)]
pub(crate) struct Taps {
    /// Grid points per sample.
    points: usize,
    /// Volume size [D, H, W].
    dims: [usize; 3],
    /// Per point: flat offsets of its 8 corners in one `[D, H, W]` volume, ordered (dz, dy, dx).
    corners: Vec<[u32; 8]>,
    /// Per point: the corner weights `(wz·wy)·wx`.
    weights: Vec<[f32; 8]>,
    /// Per point and axis (x, y, z): the fraction f (weights `1 − f`, `f`) and the derivative of the
    /// voxel position by the grid coordinate (`size / 2`, or 0 where the border clamp is active).
    fractions: Vec<[f32; 3]>,
    slopes: Vec<[f32; 3]>,
}

/// One axis of one point: lower and upper voxel, fraction and slope.
struct Axis {
    index: [usize; 2],
    fraction: f32,
    slope: f32,
}

impl Axis {
    /// `ix = ((x + 1)·size − 1) / 2` clamped to `[0, size − 1]` (border padding, `align_corners = false`).
    fn new(coord: f32, size: usize) -> Self {
        let max = size as f32 - 1.0;
        let raw = (coord + 1.0) * (size as f32 / 2.0) - 0.5;
        let pos = raw.clamp(0.0, max);
        let lower = pos.floor();
        let i0 = lower as usize;
        let slope = if (0.0..=max).contains(&raw) { size as f32 / 2.0 } else { 0.0 };
        Self { index: [i0, (i0 + 1).min(size - 1)], fraction: pos - lower, slope }
    }

    fn weights(&self) -> [f32; 2] {
        [-self.fraction + 1.0, self.fraction]
    }
}

impl Taps {
    /// The taps of `grid` (`[N, P, 3]`, (x, y, z) ∈ [−1, 1] per point) into volumes of size `dims`.
    pub fn new(grid: &[f32], dims: [usize; 3], batch: usize) -> Self {
        let points = grid.len() / 3 / batch.max(1);
        assert_eq!(grid.len(), 3 * batch * points, "grid_sample_3d: grid of {} values for batch {batch}", grid.len());
        let [d, h, w] = dims;
        let per_point: Vec<_> = grid
            .par_chunks(3)
            .map(|g| {
                let (x, y, z) = (Axis::new(g[0], w), Axis::new(g[1], h), Axis::new(g[2], d));
                let (wx, wy, wz) = (x.weights(), y.weights(), z.weights());
                let (mut corners, mut weights) = ([0u32; 8], [0f32; 8]);
                for k in 0..8 {
                    let (dz, dy, dx) = (k >> 2, (k >> 1) & 1, k & 1);
                    corners[k] = ((z.index[dz] * h + y.index[dy]) * w + x.index[dx]) as u32;
                    weights[k] = wz[dz] * wy[dy] * wx[dx];
                }
                (corners, weights, [x.fraction, y.fraction, z.fraction], [x.slope, y.slope, z.slope])
            })
            .collect();
        let mut taps = Taps {
            points,
            dims,
            corners: Vec::with_capacity(per_point.len()),
            weights: Vec::with_capacity(per_point.len()),
            fractions: Vec::with_capacity(per_point.len()),
            slopes: Vec::with_capacity(per_point.len()),
        };
        for (c, w, f, s) in per_point {
            taps.corners.push(c);
            taps.weights.push(w);
            taps.fractions.push(f);
            taps.slopes.push(s);
        }
        taps
    }

    fn volume(&self) -> usize {
        self.dims.iter().product()
    }

    /// The samples at the grid points: `[N, C, D, H, W]` → `[N, C, P]`.
    pub fn forward(&self, input: &[f32], channels: usize) -> Vec<f32> {
        let (v, p) = (self.volume(), self.points);
        let mut out = vec![0.0; input.len() / v.max(1) * p];
        out.par_chunks_mut(p.max(1)).zip(input.par_chunks(v.max(1))).enumerate().for_each(|(plane, (out, vol))| {
            let n = plane / channels.max(1);
            let taps = self.corners[n * p..][..p].iter().zip(&self.weights[n * p..][..p]);
            for (o, (corners, weights)) in out.iter_mut().zip(taps) {
                *o = corners.iter().zip(weights).fold(0.0, |acc, (&c, &w)| acc + vol[c as usize] * w);
            }
        });
        out
    }

    /// The input gradient for output gradient `grad` (`[N, C, P]` → `[N, C, D, H, W]`): each
    /// output's gradient times each corner weight, added into that corner, corner by corner.
    pub fn input_grad(&self, grad: &[f32], channels: usize) -> Vec<f32> {
        let (v, p) = (self.volume(), self.points);
        let mut out = vec![0.0; grad.len() / p.max(1) * v];
        out.par_chunks_mut(v.max(1)).zip(grad.par_chunks(p.max(1))).enumerate().for_each(|(plane, (vol, g))| {
            let n = plane / channels.max(1);
            let (corners, weights) = (&self.corners[n * p..][..p], &self.weights[n * p..][..p]);
            for k in 0..8 {
                for ((c, w), &g) in corners.iter().zip(weights).zip(g) {
                    vol[c[k] as usize] += g * w[k];
                }
            }
        });
        out
    }

    /// The grid gradient (`[N, P, 3]`) for output gradient `grad` (`[N, C, P]`) and `input`
    /// (`[N, C, D, H, W]`): per axis, the slope times `Σ_c grad · ∂sample/∂fraction`.
    pub fn grid_grad(&self, input: &[f32], grad: &[f32], channels: usize) -> Vec<f32> {
        let (v, p) = (self.volume(), self.points);
        let mut out = vec![0.0; 3 * grad.len() / channels.max(1)];
        out.par_chunks_mut(3).enumerate().for_each(|(point, out)| {
            let (n, q) = (point / p, point % p);
            let [fx, fy, fz] = self.fractions[point];
            let (wx, wy, wz) = ([1.0 - fx, fx], [1.0 - fy, fy], [1.0 - fz, fz]);
            let mut d = [0.0f32; 3];
            for c in 0..channels {
                let (vol, g) = (&input[(n * channels + c) * v..][..v], grad[(n * channels + c) * p + q]);
                let value = |k: usize| vol[self.corners[point][k] as usize];
                for k in 0..8 {
                    let (dz, dy, dx) = (k >> 2, (k >> 1) & 1, k & 1);
                    let sign = |bit: usize| if bit == 1 { 1.0 } else { -1.0 };
                    let gv = g * value(k);
                    d[0] += gv * sign(dx) * wz[dz] * wy[dy];
                    d[1] += gv * sign(dy) * wz[dz] * wx[dx];
                    d[2] += gv * sign(dz) * wy[dy] * wx[dx];
                }
            }
            for (o, (d, s)) in out.iter_mut().zip(d.iter().zip(self.slopes[point])) {
                *o = d * s;
            }
        });
        out
    }
}
