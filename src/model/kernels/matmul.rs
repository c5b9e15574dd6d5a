//! The general product on row-major slices (the `gemm` crate), and a cache-friendly transpose.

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

/// w [rows, cols] → wᵀ [cols, rows], in tiles that stay in cache (a column walk over a large
/// matrix touches a new cache line per value).
pub(crate) fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    const TILE: usize = 32;
    let mut t = vec![0.0; w.len()];
    for i0 in (0..rows).step_by(TILE) {
        for j0 in (0..cols).step_by(TILE) {
            for i in i0..(i0 + TILE).min(rows) {
                for j in j0..(j0 + TILE).min(cols) {
                    t[j * rows + i] = w[i * cols + j];
                }
            }
        }
    }
    t
}
