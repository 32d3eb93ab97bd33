//! A bounds-checked view of the `gemm` crate's f32 matrix product (the kernel Flex's own matmul and
//! convolutions call), for the hand-written convolution: strided operands, so transposed operands
//! and accumulation into an existing result cost no copy. The only `unsafe` of this crate.
#![allow(unsafe_code)]

/// A strided `rows × cols` matrix in a slice: element (i, j) at `i·row_stride + j·col_stride`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Matrix<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a> Matrix<'a> {
    /// A row-major matrix: element (i, j) at `i·row_stride + j`.
    pub fn row_major(data: &'a [f32], rows: usize, cols: usize, row_stride: usize) -> Self {
        Self { data, rows, cols, row_stride, col_stride: 1 }
    }

    /// The transposed view (no copy).
    pub fn t(self) -> Self {
        Self { rows: self.cols, cols: self.rows, row_stride: self.col_stride, col_stride: self.row_stride, ..self }
    }

    /// Panics unless every element lies inside `data`.
    fn check(&self, what: &str) {
        if self.rows > 0 && self.cols > 0 {
            let last = (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride;
            assert!(last < self.data.len(), "gemm: {what} {self:?} overruns its {} values", self.data.len());
        }
    }
}

/// `dst = lhs · rhs`, or `dst += lhs · rhs` with `accumulate`, for a row-major `dst` of
/// `lhs.rows × rhs.cols` with row stride `dst_stride`. `parallel` lets gemm split the product over
/// the rayon pool (it splits rows and columns of `dst`, never the inner dimension, so the result does
/// not depend on the thread count).
pub(crate) fn matmul(dst: &mut [f32], dst_stride: usize, accumulate: bool, lhs: Matrix, rhs: Matrix, parallel: bool) {
    assert_eq!(lhs.cols, rhs.rows, "gemm: inner dimensions differ");
    lhs.check("lhs");
    rhs.check("rhs");
    let out = Matrix::row_major(dst, lhs.rows, rhs.cols, dst_stride);
    out.check("dst");
    if lhs.rows == 0 || rhs.cols == 0 {
        return;
    }
    let parallelism = if parallel { gemm::Parallelism::Rayon(0) } else { gemm::Parallelism::None };
    // SAFETY: the three checks above keep every element gemm reads or writes inside its slice; `dst`
    // is borrowed mutably, so it aliases neither operand.
    unsafe {
        gemm::gemm(
            lhs.rows,
            rhs.cols,
            lhs.cols,
            dst.as_mut_ptr(),
            1,
            dst_stride as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strided_product_and_accumulation_match_the_definition() {
        // lhs 2×3 row-major in a padded buffer (row stride 4); rhs given as its 2×3 transpose.
        let lhs = [1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0, 0.0];
        let rhs_t = [1.0, 0.0, 2.0, 0.0, 1.0, 1.0];
        let mut dst = vec![10.0; 4];
        let (a, b) = (Matrix::row_major(&lhs, 2, 3, 4), Matrix::row_major(&rhs_t, 2, 3, 3).t());
        matmul(&mut dst, 2, false, a, b, false);
        assert_eq!(dst, [7.0, 5.0, 16.0, 11.0]);
        matmul(&mut dst, 2, true, a, b, true);
        assert_eq!(dst, [14.0, 10.0, 32.0, 22.0]);
    }

    #[test]
    #[should_panic(expected = "overruns")]
    fn an_operand_past_its_slice_is_refused() {
        let mut dst = vec![0.0; 4];
        matmul(&mut dst, 2, false, Matrix::row_major(&[1.0; 5], 2, 3, 3), Matrix::row_major(&[1.0; 6], 3, 2, 2), false);
    }
}
