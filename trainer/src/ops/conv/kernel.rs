//! Stride-1 "same" convolutions (odd kernel k, zero padding k / 2, PyTorch `conv2d`/`conv3d` with
//! `padding=k//2`) on contiguous f32 buffers as im2col + gemm, forward and backward:
//! - forward: `Y_n = W · col(X_n) (+ b)`, with `W` the `[C_out, C_in·taps]` weight matrix;
//! - input gradient: the same convolution of the output gradient with the kernel flipped in space
//!   and its channel axes swapped (the transpose of a "same" convolution with an odd kernel);
//! - weight gradient: `dW = Σ_n G_n · col(X_n)ᵀ`, one gemm with the positions as inner dimension.
//!
//! Burn 0.22.1's default convolution backward computes the weight gradient as a convolution whose
//! kernel is the whole output gradient, which took half of a cpu-small training step
//! (docs/performance.md). Every sum here runs in an order fixed by the shapes (never by the thread
//! count), so results are reproducible.
//!
//! 2-D convolutions are 3-D ones with depth 1 and kernel depth 1.

use std::cell::Cell;
use std::ops::Range;

use rayon::prelude::*;

use crate::ops::gemm::{Matrix, matmul};

/// About this many output positions per im2col tile (whole lines of W positions).
const TILE_COLUMNS: usize = 512;

/// Positions per weight-gradient partial sum: a fixed size, so that the order of the sums does not
/// depend on how many threads run them.
const CHUNK_COLUMNS: usize = 2048;

/// Shapes of one convolution. In 2-D, `dims[0]` and `kernel[0]` are 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ConvGeometry {
    /// Batch N.
    pub batch: usize,
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// Spatial size [D, H, W] of input and output.
    pub dims: [usize; 3],
    /// Kernel size [kd, kh, kw], each odd.
    pub kernel: [usize; 3],
}

impl ConvGeometry {
    /// Positions per channel, D·H·W.
    pub fn positions(&self) -> usize {
        self.dims.iter().product()
    }

    /// Kernel taps, kd·kh·kw.
    pub fn taps(&self) -> usize {
        self.kernel.iter().product()
    }

    /// Rows of the im2col matrix (columns of the weight matrix), C_in·taps.
    fn rows(&self) -> usize {
        self.c_in * self.taps()
    }

    /// The geometry of the input-gradient convolution (channels swapped).
    fn transposed(&self) -> Self {
        Self { c_in: self.c_out, c_out: self.c_in, ..*self }
    }

    /// Tiles of whole lines (runs of W positions), about [`TILE_COLUMNS`] positions each.
    fn tiles(&self) -> Vec<Range<usize>> {
        let [d, h, w] = self.dims;
        let lines = d * h;
        let per = (TILE_COLUMNS / w).clamp(1, lines.max(1));
        (0..lines).step_by(per).map(|l| l..(l + per).min(lines)).collect()
    }
}

/// Y = conv(X, W) + b.
///
/// # Shapes
/// - `x`: `[N, C_in, D, H, W]`, `weight`: `[C_out, C_in, kd, kh, kw]`, `bias`: `[C_out]`
/// - output: `[N, C_out, D, H, W]`
pub(crate) fn forward(x: &[f32], weight: &[f32], bias: Option<&[f32]>, g: &ConvGeometry) -> Vec<f32> {
    assert_eq!(x.len(), g.batch * g.c_in * g.positions(), "conv: input size");
    assert_eq!(weight.len(), g.c_out * g.rows(), "conv: weight size");
    let (p, w_line) = (g.positions(), g.dims[2]);
    // One sample per task; with fewer samples than threads, each gemm and im2col is split instead.
    let nested = g.batch < rayon::current_num_threads();
    let weight = Matrix::row_major(weight, g.c_out, g.rows(), g.rows());
    let mut y = vec![0.0; g.batch * g.c_out * p];
    y.par_chunks_mut(g.c_out * p).zip(x.par_chunks(g.c_in * p)).for_each(|(y_n, x_n)| {
        if let Some(bias) = bias {
            y_n.chunks_mut(p).zip(bias).for_each(|(row, &b)| row.fill(b));
        }
        for lines in g.tiles() {
            let p0 = lines.start * w_line;
            with_columns(x_n, g, lines, nested, |col| matmul(&mut y_n[p0..], p, bias.is_some(), weight, col, nested));
        }
    });
    y
}

/// dX for output gradient `grad`: the convolution of `grad` with W flipped in space, channels swapped.
///
/// # Shapes
/// - `grad`: `[N, C_out, D, H, W]`, `weight`: `[C_out, C_in, kd, kh, kw]`; output `[N, C_in, D, H, W]`
pub(crate) fn input_grad(grad: &[f32], weight: &[f32], g: &ConvGeometry) -> Vec<f32> {
    let taps = g.taps();
    let mut flipped = vec![0.0; weight.len()];
    for co in 0..g.c_out {
        for ci in 0..g.c_in {
            let src = &weight[(co * g.c_in + ci) * taps..][..taps];
            let dst = &mut flipped[(ci * g.c_out + co) * taps..][..taps];
            dst.iter_mut().zip(src.iter().rev()).for_each(|(d, &s)| *d = s);
        }
    }
    forward(grad, &flipped, None, &g.transposed())
}

/// dW = Σ_n G_n · col(X_n)ᵀ, summed over fixed chunks of positions in order.
///
/// # Shapes
/// - `x`: `[N, C_in, D, H, W]`, `grad`: `[N, C_out, D, H, W]`; output `[C_out, C_in, kd, kh, kw]`
pub(crate) fn weight_grad(x: &[f32], grad: &[f32], g: &ConvGeometry) -> Vec<f32> {
    let (p, rows, w_line) = (g.positions(), g.rows(), g.dims[2]);
    let tiles = g.tiles();
    let per_chunk = (CHUNK_COLUMNS / tiles.first().map_or(1, |t| t.len() * w_line)).max(1);
    let chunks: Vec<(usize, &[Range<usize>])> =
        (0..g.batch).flat_map(|n| tiles.chunks(per_chunk).map(move |c| (n, c))).collect();
    let nested = chunks.len() < rayon::current_num_threads();
    let partials: Vec<Vec<f32>> = chunks
        .par_iter()
        .map(|(n, chunk)| {
            let mut dw = vec![0.0; g.c_out * rows];
            let (x_n, g_n) = (&x[n * g.c_in * p..][..g.c_in * p], &grad[n * g.c_out * p..][..g.c_out * p]);
            for (i, lines) in chunk.iter().enumerate() {
                let (p0, t) = (lines.start * w_line, lines.len() * w_line);
                let g_tile = Matrix::row_major(&g_n[p0..], g.c_out, t, p);
                with_columns(x_n, g, lines.clone(), nested, |col| {
                    matmul(&mut dw, rows, i > 0, g_tile, col.t(), nested)
                });
            }
            dw
        })
        .collect();
    let mut partials = partials.into_iter();
    let mut dw = partials.next().unwrap_or_else(|| vec![0.0; g.c_out * rows]);
    for partial in partials {
        dw.iter_mut().zip(&partial).for_each(|(a, b)| *a += b);
    }
    dw
}

/// db = Σ_{n, positions} G.
pub(crate) fn bias_grad(grad: &[f32], g: &ConvGeometry) -> Vec<f32> {
    let p = g.positions();
    (0..g.c_out).map(|co| (0..g.batch).map(|n| grad[(n * g.c_out + co) * p..][..p].iter().sum::<f32>()).sum()).collect()
}

thread_local! {
    /// The im2col buffer of this thread, reused across calls (taken while in use: a thread waiting
    /// inside a parallel gemm may start another tile).
    static COLUMNS: Cell<Vec<f32>> = const { Cell::new(Vec::new()) };
}

/// Calls `f` with the `[C_in·taps, t]` im2col matrix of `lines` of one sample `x_n` (`[C_in, D, H, W]`):
/// row (ci, a, b, c), column (d, h, w) holds `x[ci, d + a − kd/2, h + b − kh/2, w + c − kw/2]`, zero
/// outside. A 1×1×1 kernel reads the sample in place. `parallel` fills the rows on the rayon pool.
fn with_columns(x_n: &[f32], g: &ConvGeometry, lines: Range<usize>, parallel: bool, f: impl FnOnce(Matrix)) {
    let (p, w_line) = (g.positions(), g.dims[2]);
    let t = lines.len() * w_line;
    if g.taps() == 1 {
        return f(Matrix::row_major(&x_n[lines.start * w_line..], g.c_in, t, p));
    }
    let mut col = COLUMNS.take();
    col.resize(g.rows() * t, 0.0);
    let fill = |(r, row): (usize, &mut [f32])| im2col_row(x_n, g, &lines, r, row);
    match parallel {
        true => col.par_chunks_mut(t).enumerate().for_each(fill),
        false => col.chunks_mut(t).enumerate().for_each(fill),
    }
    f(Matrix::row_major(&col, g.rows(), t, t));
    COLUMNS.set(col);
}

/// Row `r` = (ci, a, b, c) of the im2col matrix of `lines`: the channel's values shifted by the
/// tap's offset as one copy of the flattened plane, then the positions whose source lies in the
/// zero padding (left or right of a line, above or below a plane, before or after the volume)
/// cleared.
fn im2col_row(x_n: &[f32], g: &ConvGeometry, lines: &Range<usize>, r: usize, row: &mut [f32]) {
    let ([d_size, h_size, w], [kd, kh, kw]) = (g.dims, g.kernel);
    let (ci, tap) = (r / g.taps(), r % g.taps());
    let offset = |k: usize, size: usize| tap_index(tap, k, [kd, kh, kw]) as isize - (size / 2) as isize;
    let [dz, dy, dx] = [offset(0, kd), offset(1, kh), offset(2, kw)];
    let plane = &x_n[ci * g.positions()..][..g.positions()];
    let start = (lines.start * w) as isize + (dz * h_size as isize + dy) * w as isize + dx;
    shifted_copy(row, plane, start);
    for (out, line) in row.chunks_mut(w).zip(lines.clone()) {
        let (d, h) = ((line / h_size) as isize, (line % h_size) as isize);
        if !(0..d_size as isize).contains(&(d + dz)) || !(0..h_size as isize).contains(&(h + dy)) {
            out.fill(0.0);
        } else if dx < 0 {
            out[..(-dx) as usize].fill(0.0);
        } else if dx > 0 {
            out[w - dx as usize..].fill(0.0);
        }
    }
}

/// Index of kernel axis `axis` (0: depth, 1: height, 2: width) of flat tap `tap`.
fn tap_index(tap: usize, axis: usize, [_, kh, kw]: [usize; 3]) -> usize {
    match axis {
        0 => tap / (kh * kw),
        1 => tap / kw % kh,
        _ => tap % kw,
    }
}

/// `out[i] = source[start + i]` where that index exists, else 0.
fn shifted_copy(out: &mut [f32], source: &[f32], start: isize) {
    let (n, len) = (out.len() as isize, source.len() as isize);
    let (lo, hi) = ((-start).clamp(0, n), (len - start).clamp(0, n));
    if hi <= lo {
        return out.fill(0.0);
    }
    let (lo, hi) = (lo as usize, hi as usize);
    out[..lo].fill(0.0);
    out[hi..].fill(0.0);
    out[lo..hi].copy_from_slice(&source[(lo as isize + start) as usize..(hi as isize + start) as usize]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use latentfusion_core::seed::rng;

    use crate::ops::reference::uniform;

    /// Direct-loop "same" convolution in f64.
    fn naive(x: &[f32], weight: &[f32], bias: &[f32], g: &ConvGeometry) -> Vec<f64> {
        let ([d, h, w], [kd, kh, kw]) = (g.dims, g.kernel);
        let mut y = vec![0.0; g.batch * g.c_out * d * h * w];
        let at = |v: isize, size: usize| (v >= 0 && (v as usize) < size).then_some(v as usize);
        for n in 0..g.batch {
            for co in 0..g.c_out {
                for (q, out) in y[(n * g.c_out + co) * d * h * w..][..d * h * w].iter_mut().enumerate() {
                    let (z, yy, xx) = ((q / (h * w)) as isize, (q / w % h) as isize, (q % w) as isize);
                    let mut acc = f64::from(bias[co]);
                    for ci in 0..g.c_in {
                        for tap in 0..kd * kh * kw {
                            let (a, b, c) = ((tap / (kh * kw)) as isize, (tap / kw % kh) as isize, (tap % kw) as isize);
                            let src = (
                                at(z + a - (kd / 2) as isize, d),
                                at(yy + b - (kh / 2) as isize, h),
                                at(xx + c - (kw / 2) as isize, w),
                            );
                            if let (Some(sz), Some(sy), Some(sx)) = src {
                                let wv = weight[(co * g.c_in + ci) * kd * kh * kw + tap];
                                acc += f64::from(wv)
                                    * f64::from(x[(n * g.c_in + ci) * d * h * w + (sz * h + sy) * w + sx]);
                            }
                        }
                    }
                    *out = acc;
                }
            }
        }
        y
    }

    #[test]
    fn forward_matches_the_direct_loop_in_2d_3d_and_1x1() {
        let cases = [
            ConvGeometry { batch: 2, c_in: 3, c_out: 4, dims: [1, 5, 7], kernel: [1, 3, 3] },
            ConvGeometry { batch: 3, c_in: 2, c_out: 3, dims: [4, 3, 5], kernel: [3, 3, 3] },
            ConvGeometry { batch: 2, c_in: 5, c_out: 2, dims: [2, 3, 4], kernel: [1, 1, 1] },
            // More lines than one tile (TILE_COLUMNS / 8 = 64 lines per tile, 100 lines).
            ConvGeometry { batch: 1, c_in: 2, c_out: 3, dims: [1, 100, 8], kernel: [1, 3, 3] },
            // 1 × 1 and 1 × 2 planes: most taps read only padding (a shift past the whole plane).
            ConvGeometry { batch: 2, c_in: 2, c_out: 2, dims: [1, 1, 1], kernel: [1, 3, 3] },
            ConvGeometry { batch: 1, c_in: 1, c_out: 2, dims: [1, 1, 2], kernel: [1, 5, 5] },
        ];
        for (i, g) in cases.iter().enumerate() {
            let mut rng = rng(11, &[i as u64]);
            let x = uniform(&mut rng, g.batch * g.c_in * g.positions(), -1.0, 1.0);
            let w = uniform(&mut rng, g.c_out * g.rows(), -1.0, 1.0);
            let b = uniform(&mut rng, g.c_out, -1.0, 1.0);
            let got = forward(&x, &w, Some(&b), g);
            let want = naive(&x, &w, &b, g);
            let err = got.iter().zip(&want).map(|(a, b)| (f64::from(*a) - b).abs()).fold(0.0, f64::max);
            assert!(err < 1e-5, "{g:?}: {err}");
        }
    }
}
