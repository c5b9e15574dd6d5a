//! The general product on row-major slices (the `gemm` crate), and a cache-friendly transpose.

use super::simd::with_simd;

/// Products smaller than this many multiply–adds run on one thread (splitting costs more).
const PARALLEL_WORK: usize = 1 << 18;

/// out [m, n] = op(a)·op(b), or += with `accumulate`; op(a) is [m, k] (a is stored [k, m]
/// when `ta`), op(b) is [k, n] (b is stored [n, k] when `tb`).
pub(crate) fn matmul(out: &mut [f32], a: &[f32], b: &[f32], (m, k, n): (usize, usize, usize), ta: bool, tb: bool, accumulate: bool) {
    assert!(out.len() == m * n && a.len() == m * k && b.len() == k * n, "host matmul: sizes {m}x{k}x{n} do not fit the buffers");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            out.fill(0.0);
        }
        return;
    }
    let (lhs_cs, lhs_rs) = if ta { (m as isize, 1) } else { (1, k as isize) };
    let (rhs_cs, rhs_rs) = if tb { (k as isize, 1) } else { (1, n as isize) };
    let parallelism = if m * n * k >= PARALLEL_WORK { gemm::Parallelism::Rayon(0) } else { gemm::Parallelism::None };
    // SAFETY: the buffers hold m·n, m·k and k·n values (asserted above) and the strides address
    // exactly those (row-major, or its transpose); `out` does not alias the inputs (&mut).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            lhs_cs,
            lhs_rs,
            b.as_ptr(),
            rhs_cs,
            rhs_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// w [rows, cols] → wᵀ [cols, rows].
pub(crate) fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    assert_eq!(w.len(), rows * cols, "transpose: a [{rows}, {cols}] matrix holds {} values", w.len());
    let mut t = vec![0.0; w.len()];
    transpose_into(&mut t, rows, w, cols, rows, cols);
    t
}

with_simd! {
    /// dst[j·dst_stride + i] = src[i·src_stride + j] for i < rows, j < cols: a [rows, cols]
    /// block of `src` written transposed into `dst`. In 32 × 32 tiles that stay in cache (a
    /// column walk over a large matrix touches a new cache line per value), each cut into
    /// 8 × 8 blocks held in registers, which the vector code turns into eight loads, shuffles
    /// and eight stores.
    pub(crate) fn transpose_into(dst: &mut [f32], dst_stride: usize, src: &[f32], src_stride: usize, rows: usize, cols: usize) {
        const TILE: usize = 32;
        const B: usize = 8;
        if rows == 0 || cols == 0 {
            return;
        }
        assert!(
            src.len() >= (rows - 1) * src_stride + cols && dst.len() >= (cols - 1) * dst_stride + rows,
            "transpose: a [{rows}, {cols}] block does not fit the buffers"
        );
        for i0 in (0..rows).step_by(TILE) {
            for j0 in (0..cols).step_by(TILE) {
                let (i_end, j_end) = ((i0 + TILE).min(rows), (j0 + TILE).min(cols));
                let mut i = i0;
                while i < i_end {
                    let mut j = j0;
                    while j < j_end {
                        if i + B <= i_end && j + B <= j_end {
                            let mut block = [[0.0f32; B]; B];
                            for (r, row) in block.iter_mut().enumerate() {
                                let at = (i + r) * src_stride + j;
                                row.copy_from_slice(&src[at..at + B]);
                            }
                            let columns: [[f32; B]; B] = std::array::from_fn(|c| std::array::from_fn(|r| block[r][c]));
                            for (c, column) in columns.iter().enumerate() {
                                let at = (j + c) * dst_stride + i;
                                dst[at..at + B].copy_from_slice(column);
                            }
                        } else {
                            for r in i..(i + B).min(i_end) {
                                for c in j..(j + B).min(j_end) {
                                    dst[c * dst_stride + r] = src[r * src_stride + c];
                                }
                            }
                        }
                        j += B;
                    }
                    i += B;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_transpose_puts_every_value_across_the_diagonal_and_back() {
        // Shapes on and off the 8 × 8 blocks and the 32 × 32 tiles.
        for (rows, cols) in [(1, 1), (3, 5), (8, 8), (9, 17), (32, 64), (37, 70), (100, 2048)] {
            let w: Vec<f32> = (0..rows * cols).map(|v| v as f32).collect();
            let t = transpose(&w, rows, cols);
            for i in 0..rows {
                for j in 0..cols {
                    assert_eq!(t[j * rows + i], w[i * cols + j], "[{rows}, {cols}] at ({i}, {j})");
                }
            }
            assert_eq!(transpose(&t, cols, rows), w, "[{rows}, {cols}] twice");
        }
    }

    #[test]
    fn a_block_is_written_into_its_place_and_nothing_else() {
        // A [5, 11] block of a row stride 13 into a destination of stride 7: the rest untouched.
        let src: Vec<f32> = (0..5 * 13).map(|v| v as f32).collect();
        let mut dst = vec![-1.0; 11 * 7];
        transpose_into(&mut dst, 7, &src, 13, 5, 11);
        for c in 0..11 {
            for r in 0..7 {
                let want = if r < 5 { src[r * 13 + c] } else { -1.0 };
                assert_eq!(dst[c * 7 + r], want, "({c}, {r})");
            }
        }
    }
}
