//! Products x·W for host training with W packed once into panels of 64 columns ([`Panels`]),
//! on kernels of our own — AVX-512 (6 rows × 64 columns of accumulators in registers) or AVX2 +
//! FMA (6 rows × 16 columns, four strips per panel: 12 of its 16 vector registers) — for the
//! recurrent maps that are multiplied at every step of a sequence (35 decoder steps, 15 encoder
//! steps, 5 discriminator steps per pass). The general product (the `gemm` crate) repacks its
//! right operand on every call: for the decoder's [522, 2048] map at 100 rows that is 4 MB a
//! step, and ran the backward product (100×2048 by 2048×522) well below its usual rate.
//!
//! (The weight gradients over all steps at once, thousands of rows deep, stay on `gemm`: this
//! kernel with a packed slice of dy was slower there; docs/PERFORMANCE.md has the figures.)
//!
//! Without AVX-512 or AVX2 + FMA, [`Panels::pack`] gives `None`; callers then use the general
//! product.

use rayon::join;

use super::simd::Isa;

/// Columns per panel: four 16-lane vectors.
const NR: usize = 64;
/// Rows per register block: 6 × 4 accumulators + 4 panel vectors + a broadcast of the 32
/// vector registers.
const MR: usize = 6;
/// Depth of one pass over a panel: a [128, 64] slice of it (32 KB) stays in L1 while the row
/// blocks of the left operand go by.
const KC: usize = 128;
/// Rows of the left operand per pass over the panels: a depth slice of 120 rows (61 KB) stays
/// near the core while the panels go by (the encoder's 700 rows at once did not).
const MC: usize = 120;
/// Products smaller than this many multiply–adds run on one thread.
const PARALLEL_WORK: usize = 1 << 18;

/// W [k, n] as ⌈n / 64⌉ panels of [k, 64], row-major within a panel, the last one padded with
/// zeros, starting on a cache line (vector loads of a panel never straddle two lines).
///
/// The values live in a plain `Vec<f32>` with the aligned start found inside it, not in an
/// allocation with 64-byte alignment: glibc's aligned allocations of these multi-megabyte
/// blocks, made and freed every iteration, were not reused and the heap grew every iteration.
pub(super) struct Panels {
    k: usize,
    n: usize,
    kernel: Kernel,
    buf: Vec<f32>,
    /// Index in `buf` of the first value, 64-byte aligned.
    start: usize,
}

/// The instruction sets a product kernel is written for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kernel {
    Avx512,
    Avx2,
}

/// The kernels this CPU can run, fastest first (empty where it has neither): an AVX-512 CPU runs
/// the AVX2 kernel too.
pub(super) fn kernels() -> Vec<Kernel> {
    match Isa::detect() {
        Isa::Avx512 => vec![Kernel::Avx512, Kernel::Avx2],
        Isa::Avx2 => vec![Kernel::Avx2],
        Isa::Portable => Vec::new(),
    }
}

impl Panels {
    /// Zeroed storage for `len` values starting on a cache line.
    fn zeroed(k: usize, n: usize, kernel: Kernel, len: usize) -> Panels {
        let buf = vec![0.0f32; len + 16];
        let start = buf.as_ptr().align_offset(64);
        assert!(start < 16, "an f32 buffer reaches a 64-byte boundary within 16 values");
        Panels { k, n, kernel, buf, start }
    }

    fn len(&self) -> usize {
        self.n.div_ceil(NR) * self.k * NR
    }

    fn data(&self) -> &[f32] {
        &self.buf[self.start..self.start + self.len()]
    }

    /// Packs W [k, n] (row-major) for the fastest kernel this CPU runs; `None` where it runs
    /// none of them.
    pub(super) fn pack(w: &[f32], k: usize, n: usize) -> Option<Panels> {
        kernels().first().map(|&kernel| Panels::pack_for(w, k, n, kernel))
    }

    /// Packs W [k, n] for `kernel` (one of [`kernels`]: the caller checks).
    pub(super) fn pack_for(w: &[f32], k: usize, n: usize, kernel: Kernel) -> Panels {
        assert_eq!(w.len(), k * n, "panels: a [{k}, {n}] matrix holds {} values, not {}", k * n, w.len());
        assert!(kernels().contains(&kernel), "panels: this CPU does not run the {kernel:?} kernel");
        // Written once, in order (a zeroed buffer first would write the megabytes twice: the
        // dgates of every weight gradient are packed here).
        let count = n.div_ceil(NR);
        let len = count * k * NR;
        let mut buf: Vec<f32> = Vec::with_capacity(len + 16);
        let start = buf.as_ptr().align_offset(64);
        assert!(start < 16, "an f32 buffer reaches a 64-byte boundary within 16 values");
        buf.resize(start, 0.0);
        for i in 0..count {
            let (c0, width) = (i * NR, NR.min(n - i * NR));
            for row in 0..k {
                buf.extend_from_slice(&w[row * n + c0..row * n + c0 + width]);
                buf.resize(buf.len() + NR - width, 0.0);
            }
        }
        debug_assert_eq!(buf.len(), start + len);
        Panels { k, n, kernel, buf, start }
    }

    /// Packs Wᵀ [n, k] of W [k, n] (row-major) for the fastest kernel this CPU runs, straight
    /// from W: a panel of Wᵀ's columns is a block of W's rows, transposed into place (no
    /// transposed copy of W first).
    pub(super) fn pack_transposed(w: &[f32], k: usize, n: usize) -> Option<Panels> {
        let &kernel = kernels().first()?;
        assert_eq!(w.len(), k * n, "panels: a [{k}, {n}] matrix holds {} values, not {}", k * n, w.len());
        // Wᵀ is [n, k]: its panels hold k columns in ⌈k / 64⌉ panels of n rows.
        let count = k.div_ceil(NR);
        let mut p = Panels::zeroed(n, k, kernel, count * n * NR);
        let (start, len) = (p.start, p.len());
        for (i, panel) in p.buf[start..start + len].chunks_exact_mut((n * NR).max(1)).enumerate().take(count) {
            let (r0, width) = (i * NR, NR.min(k - i * NR));
            super::matmul::transpose_into(panel, NR, &w[r0 * n..], n, width, n);
        }
        Some(p)
    }

    /// out [m, n] = a [m, k] · W, or += with `accumulate`.
    pub(super) fn product(&self, a: &[f32], m: usize, out: &mut [f32], accumulate: bool) {
        let (k, n) = (self.k, self.n);
        assert!(
            a.len() == m * k && out.len() == m * n,
            "panels: a {m}x{k} by {k}x{n} product does not fit the buffers ({}, {})",
            a.len(),
            out.len()
        );
        if m == 0 || n == 0 {
            return;
        }
        if k == 0 {
            if !accumulate {
                out.fill(0.0);
            }
            return;
        }
        let count = n.div_ceil(NR);
        let target = Target(out.as_mut_ptr());
        let run = |range: std::ops::Range<usize>| {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `pack_for` made panels only for a kernel whose instructions the CPU has;
            // `a` holds m·k values and `out` m·n (asserted above); the kernel reads panel p's
            // k·64 values and writes columns 64p..min(64p + 64, n) of the m rows, disjoint
            // between the ranges of a `join`.
            unsafe {
                match self.kernel {
                    Kernel::Avx512 => avx512::product(self, a, m, target.get(), accumulate, range),
                    Kernel::Avx2 => avx2::product(self, a, m, target.get(), accumulate, range),
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                let _ = (&target, range);
                unreachable!("panels are only packed on x86_64")
            }
        };
        if m * n * k >= PARALLEL_WORK && count >= 2 {
            // Each half writes its own columns of every row.
            join(|| run(0..count / 2), || run(count / 2..count));
        } else {
            run(0..count);
        }
    }
}

impl Clone for Panels {
    // Field by field would copy `buf` to a new address where `start` may not be aligned.
    fn clone(&self) -> Panels {
        let mut p = Panels::zeroed(self.k, self.n, self.kernel, self.len());
        let (start, len) = (p.start, p.len());
        p.buf[start..start + len].copy_from_slice(self.data());
        p
    }
}

impl PartialEq for Panels {
    fn eq(&self, other: &Panels) -> bool {
        (self.k, self.n, self.kernel) == (other.k, other.n, other.kernel) && self.data() == other.data()
    }
}

impl std::fmt::Debug for Panels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Panels [{}, {}] ({:?})", self.k, self.n, self.kernel)
    }
}

/// The output, shared by the two halves of a parallel product (they write disjoint columns).
struct Target(*mut f32);

/// Where a register block's results go: R rows of the first `cols` values from `c`, `ldc`
/// apart, written or (`add`) added to what is there.
#[derive(Clone, Copy)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct OutBlock {
    c: *mut f32,
    ldc: usize,
    cols: usize,
    add: bool,
}
// SAFETY: see the products: concurrent users write disjoint elements.
unsafe impl Sync for Target {}

impl Target {
    // A method, so closures capture the whole (Sync) Target, not its pointer field.
    fn get(&self) -> *mut f32 {
        self.0
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{KC, MC, MR, NR, OutBlock, Panels};
    use std::arch::x86_64::*;

    /// Calls `block` for `rows` (≤ 6) rows and the vectors `cols` (≤ 64) needs.
    macro_rules! dispatch {
        ($rows:expr, $cols:expr, ($($arg:expr),*)) => {{
            macro_rules! by_rows {
                ($v:literal) => {
                    match $rows {
                        6 => block::<6, $v>($($arg),*),
                        5 => block::<5, $v>($($arg),*),
                        4 => block::<4, $v>($($arg),*),
                        3 => block::<3, $v>($($arg),*),
                        2 => block::<2, $v>($($arg),*),
                        _ => block::<1, $v>($($arg),*),
                    }
                };
            }
            // A last, narrow panel computes only the vectors it has.
            match $cols.div_ceil(16) {
                4 => by_rows!(4),
                3 => by_rows!(3),
                2 => by_rows!(2),
                _ => by_rows!(1),
            }
        }};
    }

    /// Panels `range` of `p` times the m rows of `a` [m, k], into `out` [m, n].
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn product(p: &Panels, a: &[f32], m: usize, out: *mut f32, accumulate: bool, range: std::ops::Range<usize>) {
        let (k, n) = (p.k, p.n);
        let base = p.data().as_ptr();
        // SAFETY (for the block): the caller's contract (see `Panels::product`); every pointer
        // formed stays inside the panels, `a` or `out`.
        unsafe {
            for m0 in (0..m).step_by(MC) {
                let mc = MC.min(m - m0);
                for panel in range.clone() {
                    let c0 = panel * NR;
                    let cols = NR.min(n - c0);
                    for k0 in (0..k).step_by(KC) {
                        let kc = KC.min(k - k0);
                        let b = base.add((panel * k + k0) * NR);
                        // The first slice of the depth writes (or adds to) `out`, the others add.
                        let add = accumulate || k0 > 0;
                        for r0 in (m0..m0 + mc).step_by(MR) {
                            let (a, c) = (a.as_ptr().add(r0 * k + k0), out.add(r0 * n + c0));
                            dispatch!(MR.min(m - r0), cols, (kc, a, k, b, OutBlock { c, ldc: n, cols, add }));
                        }
                    }
                }
            }
        }
    }

    /// R rows × V vectors: R rows of `a` (kc values each, `stride` apart) times the panel
    /// slice `b` [kc, 64] into the first `cols` columns of R rows of `c` (stride `ldc`),
    /// written or (`add`) added.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn block<const R: usize, const V: usize>(kc: usize, a: *const f32, stride: usize, b: *const f32, out: OutBlock) {
        let OutBlock { c, ldc, cols, add } = out;
        // SAFETY (for the block): the caller passes R rows of kc values at `a`, kc·64 at `b`
        // (64-byte aligned) and R rows of at least `cols` values at `c`.
        unsafe {
            // One pointer per row, so each broadcast is one indexed load.
            let mut rows = [a; R];
            for (i, r) in rows.iter_mut().enumerate() {
                *r = a.add(i * stride);
            }
            let mut acc = [[_mm512_setzero_ps(); V]; R];
            for q in 0..kc {
                let mut bv = [_mm512_setzero_ps(); V];
                for (v, bv) in bv.iter_mut().enumerate() {
                    *bv = _mm512_load_ps(b.add(q * NR + 16 * v));
                }
                for (row, acc) in rows.iter().zip(acc.iter_mut()) {
                    let av = _mm512_set1_ps(*row.add(q));
                    for (acc, bv) in acc.iter_mut().zip(&bv) {
                        *acc = _mm512_fmadd_ps(av, *bv, *acc);
                    }
                }
            }
            for (i, acc) in acc.iter().enumerate() {
                for (v, acc) in acc.iter().enumerate() {
                    let lanes = cols.saturating_sub(16 * v).min(16);
                    let mask = ((1u32 << lanes) - 1) as __mmask16;
                    // Masked lanes are neither read nor written; wrapping_add keeps the
                    // address legal to form where the row has fewer columns left.
                    let at = c.add(i * ldc).wrapping_add(16 * v);
                    let mut value = *acc;
                    if add {
                        value = _mm512_add_ps(value, _mm512_maskz_loadu_ps(mask, at));
                    }
                    _mm512_mask_storeu_ps(at, mask, value);
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{KC, MC, MR, NR, OutBlock, Panels};
    use std::arch::x86_64::*;

    /// Columns of a panel one block covers: two 8-lane vectors, so that 6 rows of them (12
    /// accumulators) plus the two panel vectors and a broadcast fit AVX2's 16 registers.
    const STRIP: usize = 16;

    /// Calls `block` for `rows` (≤ 6) rows and the vectors `cols` (≤ 16) needs.
    macro_rules! dispatch {
        ($rows:expr, $cols:expr, ($($arg:expr),*)) => {{
            macro_rules! by_rows {
                ($v:literal) => {
                    match $rows {
                        6 => block::<6, $v>($($arg),*),
                        5 => block::<5, $v>($($arg),*),
                        4 => block::<4, $v>($($arg),*),
                        3 => block::<3, $v>($($arg),*),
                        2 => block::<2, $v>($($arg),*),
                        _ => block::<1, $v>($($arg),*),
                    }
                };
            }
            if $cols > 8 { by_rows!(2) } else { by_rows!(1) }
        }};
    }

    /// Panels `range` of `p` times the m rows of `a` [m, k], into `out` [m, n]: the same
    /// blocking as the AVX-512 kernel, each panel's 64 columns as four strips of 16.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn product(p: &Panels, a: &[f32], m: usize, out: *mut f32, accumulate: bool, range: std::ops::Range<usize>) {
        let (k, n) = (p.k, p.n);
        let base = p.data().as_ptr();
        // SAFETY (for the block): the caller's contract (see `Panels::product`); every pointer
        // formed stays inside the panels, `a` or `out`.
        unsafe {
            for m0 in (0..m).step_by(MC) {
                let mc = MC.min(m - m0);
                for panel in range.clone() {
                    let c0 = panel * NR;
                    let cols = NR.min(n - c0);
                    for k0 in (0..k).step_by(KC) {
                        let kc = KC.min(k - k0);
                        let add = accumulate || k0 > 0;
                        for s0 in (0..cols).step_by(STRIP) {
                            let width = STRIP.min(cols - s0);
                            let b = base.add((panel * k + k0) * NR + s0);
                            for r0 in (m0..m0 + mc).step_by(MR) {
                                let (a, c) = (a.as_ptr().add(r0 * k + k0), out.add(r0 * n + c0 + s0));
                                dispatch!(MR.min(m - r0), width, (kc, a, k, b, OutBlock { c, ldc: n, cols: width, add }));
                            }
                        }
                    }
                }
            }
        }
    }

    /// R rows × V vectors of 8: R rows of `a` (kc values each, `stride` apart) times the
    /// strip `b` (kc rows of a panel, 64 values apart, 32-byte aligned) into the first `cols`
    /// columns of R rows of `c` (stride `ldc`), written or (`add`) added.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn block<const R: usize, const V: usize>(kc: usize, a: *const f32, stride: usize, b: *const f32, out: OutBlock) {
        let OutBlock { c, ldc, cols, add } = out;
        // SAFETY (for the block): the caller passes R rows of kc values at `a`, kc rows of at
        // least 8·V values 64 apart at `b` and R rows of at least `cols` values at `c`.
        unsafe {
            let mut rows = [a; R];
            for (i, r) in rows.iter_mut().enumerate() {
                *r = a.add(i * stride);
            }
            let mut acc = [[_mm256_setzero_ps(); V]; R];
            for q in 0..kc {
                let mut bv = [_mm256_setzero_ps(); V];
                for (v, bv) in bv.iter_mut().enumerate() {
                    *bv = _mm256_load_ps(b.add(q * NR + 8 * v));
                }
                for (row, acc) in rows.iter().zip(acc.iter_mut()) {
                    let av = _mm256_broadcast_ss(&*row.add(q));
                    for (acc, bv) in acc.iter_mut().zip(&bv) {
                        *acc = _mm256_fmadd_ps(av, *bv, *acc);
                    }
                }
            }
            let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
            for (i, acc) in acc.iter().enumerate() {
                for (v, acc) in acc.iter().enumerate() {
                    let lanes = cols.saturating_sub(8 * v).min(8);
                    let at = c.add(i * ldc).wrapping_add(8 * v);
                    if lanes == 8 {
                        let value = if add { _mm256_add_ps(*acc, _mm256_loadu_ps(at)) } else { *acc };
                        _mm256_storeu_ps(at, value);
                    } else {
                        // Masked lanes are neither read nor written.
                        let mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes as i32), lane);
                        let value = if add { _mm256_add_ps(*acc, _mm256_maskload_ps(at, mask)) } else { *acc };
                        _mm256_maskstore_ps(at, mask, value);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// out [m, n] = op(a)·b in f64, op(a) = a [m, k] or (`ta`) a stored [k, m].
    fn naive(a: &[f32], b: &[f32], (m, k, n): (usize, usize, usize), ta: bool) -> Vec<f32> {
        let mut out = vec![0.0f64; m * n];
        for i in 0..m {
            for q in 0..k {
                let av = if ta { a[q * m + i] } else { a[i * k + q] } as f64;
                for j in 0..n {
                    out[i * n + j] += av * b[q * n + j] as f64;
                }
            }
        }
        out.into_iter().map(|v| v as f32).collect()
    }

    fn random(rng: &mut Rng, len: usize) -> Vec<f32> {
        (0..len).map(|_| rng.normal() as f32).collect()
    }

    fn assert_close(what: &str, got: &[f32], want: &[f32], k: usize, n: usize) {
        for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
            let tol = 1e-4 * (k as f32).sqrt().max(1.0) * (1.0 + w.abs());
            assert!((g - w).abs() <= tol, "{what}: [{}, {}] = {g}, want {w}", i / n, i % n);
        }
    }

    /// Rows not a multiple of 5 or 6, columns not of 16 or 64, depths past one 128-deep slice,
    /// and sizes large enough to split between threads.
    const SIZES: [(usize, usize, usize); 10] = [
        (1, 1, 1),
        (3, 5, 7),
        (10, 16, 32),
        (23, 37, 45),
        (100, 522, 2048),
        (101, 64, 522),
        (7, 300, 33),
        (6, 129, 70),
        (250, 256, 1024),
        (4, 0, 3),
    ];

    /// The kernels this CPU runs, each of them tested; where it runs none (not x86-64, or an
    /// x86-64 without AVX2 + FMA) there are no panels, and the callers' general product is the
    /// one their own tests check.
    fn each_kernel() -> Vec<Kernel> {
        let found = kernels();
        if found.is_empty() {
            assert!(Panels::pack(&[1.0], 1, 1).is_none(), "no kernel runs here, so nothing may be packed");
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            assert!(found.contains(&Kernel::Avx2), "an AVX2 + FMA CPU runs the AVX2 kernel");
        }
        found
    }

    #[test]
    fn the_packed_product_equals_the_plain_one_for_ragged_sizes() {
        let mut rng = Rng::new(7);
        for kernel in each_kernel() {
            for &(m, k, n) in &SIZES {
                let (a, w) = (random(&mut rng, m * k), random(&mut rng, k * n));
                let want = naive(&a, &w, (m, k, n), false);
                let p = Panels::pack_for(&w, k, n, kernel);
                for accumulate in [false, true] {
                    let base: Vec<f32> = (0..m * n).map(|i| (i % 5) as f32).collect();
                    let mut out = base.clone();
                    p.product(&a, m, &mut out, accumulate);
                    let want: Vec<f32> = want.iter().zip(&base).map(|(w, b)| if accumulate { w + b } else { *w }).collect();
                    assert_close(&format!("{kernel:?} {m}x{k}x{n} accumulate {accumulate}"), &out, &want, k, n);
                }
            }
        }
    }

    #[test]
    fn panels_packed_transposed_are_the_panels_of_the_transpose() {
        let mut rng = Rng::new(8);
        for &(_, k, n) in &SIZES {
            let w = random(&mut rng, k * n);
            let (Some(direct), Some(copied)) =
                (Panels::pack_transposed(&w, k, n), Panels::pack(&super::super::matmul::transpose(&w, k, n), n, k))
            else {
                return; // no kernel on this CPU: nothing is packed (tested below)
            };
            assert_eq!(direct, copied, "[{k}, {n}]");
            assert_eq!(direct.data().as_ptr() as usize % 64, 0, "panels start on a cache line");
        }
    }

    #[test]
    fn a_clone_is_aligned_and_multiplies_the_same() {
        let mut rng = Rng::new(9);
        for kernel in each_kernel() {
            let (m, k, n) = (7, 33, 130);
            let (a, w) = (random(&mut rng, m * k), random(&mut rng, k * n));
            let p = Panels::pack_for(&w, k, n, kernel);
            let q = p.clone();
            assert_eq!(p, q);
            assert_eq!(q.data().as_ptr() as usize % 64, 0, "a clone's panels start on a cache line");
            let (mut x, mut y) = (vec![0.0; m * n], vec![0.0; m * n]);
            p.product(&a, m, &mut x, false);
            q.product(&a, m, &mut y, false);
            assert_eq!(x, y);
        }
    }

    #[test]
    fn a_product_writes_only_its_output() {
        for kernel in each_kernel() {
            // The masked stores of a last, partial panel or strip must stay inside each row:
            // rows of 67 (a panel and 3) and 21 columns (a strip and 5), checked by a sentinel
            // after the matrix.
            for n in [67, 21, 3] {
                let (m, k) = (3, 4);
                let p = Panels::pack_for(&vec![1.0; k * n], k, n, kernel);
                let mut buf = vec![-1.0; m * n + 20];
                p.product(&vec![1.0; m * k], m, &mut buf[..m * n], false);
                assert!(buf[..m * n].iter().all(|&v| v == 4.0), "{kernel:?} n {n}");
                assert!(buf[m * n..].iter().all(|&v| v == -1.0), "{kernel:?} n {n}");
            }
        }
    }
}

/// One product shape timed on one of this CPU's kernels and on `gemm` (milliseconds a
/// product, and multiply–adds a second).
#[derive(Clone, Debug)]
pub struct ProductTiming {
    /// (rows, inner, columns).
    pub shape: (usize, usize, usize),
    pub kernel: String,
    pub panels_ms: f64,
    pub gemm_ms: f64,
}

/// The shapes of one training iteration's recurrent products (per step: decoder forward and
/// backward, encoder forward and backward, D forward), each on every kernel this CPU runs and
/// on `gemm`, `reps` times after one warm-up (`cargo bench --bench ops`; docs/PERFORMANCE.md).
pub fn time_products(reps: usize) -> Vec<ProductTiming> {
    fn time(reps: usize, mut f: impl FnMut()) -> f64 {
        f();
        let t = std::time::Instant::now();
        for _ in 0..reps {
            f();
        }
        t.elapsed().as_secs_f64() / reps.max(1) as f64 * 1e3
    }
    fn gemm(out: &mut [f32], a: &[f32], b: &[f32], (m, k, n): (usize, usize, usize)) {
        // SAFETY: the buffers hold m·k, k·n and m·n values and the strides address them.
        unsafe {
            gemm::gemm(
                m,
                n,
                k,
                out.as_mut_ptr(),
                1,
                n as isize,
                true,
                a.as_ptr(),
                1,
                k as isize,
                b.as_ptr(),
                1,
                n as isize,
                1.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::Rayon(0),
            )
        }
    }
    let mut rng = crate::rng::Rng::new(1);
    let mut timings = Vec::new();
    // The first five at the whole batch; the last four at a shard's 50 rows (training splits the
    // batch in two) and the decoder's recurrent gradient over a window's steps.
    let shapes = [
        (100, 522, 2048),
        (100, 2048, 522),
        (700, 256, 1024),
        (700, 1024, 256),
        (200, 512, 2048),
        (50, 512, 2048),
        (50, 2048, 512),
        (350, 256, 1024),
        (512, 250, 2048),
    ];
    for &(m, k, n) in &shapes {
        let a: Vec<f32> = (0..m * k).map(|_| rng.normal() as f32).collect();
        let w: Vec<f32> = (0..k * n).map(|_| rng.normal() as f32).collect();
        let mut out = vec![0.0; m * n];
        let gemm_ms = time(reps, || gemm(&mut out, &a, &w, (m, k, n)));
        for kernel in kernels() {
            let p = Panels::pack_for(&w, k, n, kernel);
            let panels_ms = time(reps, || p.product(&a, m, &mut out, true));
            timings.push(ProductTiming { shape: (m, k, n), kernel: format!("{kernel:?}"), panels_ms, gemm_ms });
        }
    }
    timings
}
