//! Small numeric kernels the directly computed networks share: a matrix product with a right-hand
//! matrix laid out once ([`Packed`], AVX-512 where the processor has it: the fixed weights at load,
//! the attention's keys and values once per head for all its query blocks), and an `e^x` that
//! vectorises.

use ndarray::linalg::general_mat_mul;
use ndarray::{ArrayView2, ArrayViewMut2, ShapeBuilder};

/// `e^x` for `x ≤ 0` (softmax after its maximum is taken off), relative error about 2e-7, in a
/// form the compiler vectorises: `2^n · p(r)` with `n` rounded by the float-add trick.
#[inline(always)]
pub(crate) fn exp_neg(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const ROUND: f32 = 12_582_912.0; // 1.5 · 2^23
    let x = if x > -87.0 { x } else { -87.0 };
    let t = x * LOG2E + ROUND;
    // the low bits of `t` hold n = round(x · log2 e) as an integer
    let n_int = t.to_bits() as i32 - ROUND.to_bits() as i32;
    let n = t - ROUND;
    // r = x - n·ln 2, in two parts (Cody–Waite)
    let r = x - n * 0.693_359_4 + n * 2.121_944_4e-4;
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (0.166_666_67 + r * (0.041_666_5 + r * (0.008_333_44 + r * 0.001_391_9)))));
    let scale = f32::from_bits(((n_int + 127) << 23) as u32);
    p * scale
}

/// Columns per panel of a [`Packed`] matrix (two AVX-512 registers).
const PANEL: usize = 32;
/// Rows of `a` one kernel call computes.
const ROWS: usize = 8;

/// `Σ a[i] · b[i]` over the shorter of the two, in eight running sums (so that the compiler
/// keeps them in one vector register) added at the end.
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    dot_mapped(a, b, |x| x)
}

/// `Σ f(a[i]) · b[i]` over the shorter of the two, summed as [`dot`] sums.
#[inline(always)]
pub(crate) fn dot_mapped(a: &[f32], b: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(&x, y)| f(x) * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += f(x[k]) * y[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// A fixed right-hand matrix `b [k, n]` laid out once (at load) for [`Packed::gemm`]. Where the
/// processor has AVX-512: column panels of [`PANEL`] columns, each `k × PANEL` contiguous, the
/// last padded with zeros, so that a product reads `b` straight from its panels with no packing
/// on every call, as a general matrix product must do (most of the cost for the few rows of a
/// short clip). Elsewhere `b` stays row-major and the product is ndarray's (matrixmultiply's
/// AVX2/FMA or SSE kernels, chosen at run time).
pub(crate) struct Packed {
    k: usize,
    n: usize,
    layout: Layout,
}

enum Layout {
    /// `ceil(n / PANEL)` panels of `k × PANEL`.
    Panels(Vec<f32>),
    /// `b` as given, `[k, n]`.
    RowMajor(Vec<f32>),
}

impl Packed {
    /// Lays out row-major `b [k, n]` for this processor.
    pub(crate) fn new(b: &[f32], k: usize, n: usize) -> Packed {
        Self::with_panels(b, k, n, has_avx512())
    }

    fn with_panels(b: &[f32], k: usize, n: usize, panels: bool) -> Packed {
        assert_eq!(b.len(), k * n, "b is k × n");
        Self::strided_with_panels(b, k, n, n, 1, panels)
    }

    /// Lays out `b [k, n]` read from `src` with `b[r][c] = src[r · row_stride + c · col_stride]`
    /// (a computed matrix, such as the attention's keys seen transposed or its values, laid out
    /// once for the many products that read it).
    pub(crate) fn strided(src: &[f32], k: usize, n: usize, row_stride: usize, col_stride: usize) -> Packed {
        Self::strided_with_panels(src, k, n, row_stride, col_stride, has_avx512())
    }

    fn strided_with_panels(src: &[f32], k: usize, n: usize, rs: usize, cs: usize, panels: bool) -> Packed {
        assert!(k > 0 && n > 0 && src.len() > (k - 1) * rs + (n - 1) * cs, "b fits in src");
        if !panels {
            let mut data = Vec::with_capacity(k * n);
            for r in 0..k {
                if cs == 1 {
                    data.extend_from_slice(&src[r * rs..r * rs + n]);
                } else {
                    data.extend((0..n).map(|c| src[r * rs + c * cs]));
                }
            }
            return Packed { k, n, layout: Layout::RowMajor(data) };
        }
        let count = n.div_ceil(PANEL);
        let mut data = vec![0.0f32; count * k * PANEL];
        for p in 0..count {
            let (j0, j1) = (p * PANEL, ((p + 1) * PANEL).min(n));
            let panel = &mut data[p * k * PANEL..(p + 1) * k * PANEL];
            if cs == 1 {
                for r in 0..k {
                    panel[r * PANEL..r * PANEL + (j1 - j0)].copy_from_slice(&src[r * rs + j0..r * rs + j1]);
                }
            } else {
                // column by column: each of b's columns is a run of src when rows are adjacent
                for j in j0..j1 {
                    for r in 0..k {
                        panel[r * PANEL + (j - j0)] = src[r * rs + j * cs];
                    }
                }
            }
        }
        Packed { k, n, layout: Layout::Panels(data) }
    }

    /// `c = a · b + beta · c` for row-major `a [m, k]` and `c [m, n]` with the given row strides;
    /// `beta` is 0 (c is overwritten) or 1 (added to).
    pub(crate) fn gemm(&self, m: usize, a: &[f32], lda: usize, c: &mut [f32], ldc: usize, beta: f32) {
        assert!(beta == 0.0 || beta == 1.0, "beta is 0 or 1");
        if m == 0 {
            return;
        }
        assert!(a.len() >= (m - 1) * lda + self.k && c.len() >= (m - 1) * ldc + self.n, "a and c fit");
        match &self.layout {
            Layout::RowMajor(b) => {
                let a = ArrayView2::from_shape((m, self.k).strides((lda, 1)), a).expect("a fits");
                let b = ArrayView2::from_shape((self.k, self.n), &b[..]).expect("b fits");
                let mut c = ArrayViewMut2::from_shape((m, self.n).strides((ldc, 1)), c).expect("c fits");
                general_mat_mul(1.0, &a, &b, beta, &mut c);
            }
            Layout::Panels(panels) => {
                #[cfg(target_arch = "x86_64")]
                {
                    assert!(has_avx512(), "panels are laid out for AVX-512 only");
                    // SAFETY: the processor has AVX-512F (checked above); the slices' bounds are
                    // checked above and the kernel reads and writes only within them.
                    #[allow(unsafe_code)]
                    unsafe {
                        avx512::gemm(self.k, self.n, panels, m, a, lda, c, ldc, beta == 1.0)
                    };
                }
                #[cfg(not(target_arch = "x86_64"))]
                unreachable!("panels are laid out for AVX-512 only: {}", panels.len());
            }
        }
    }
}

/// `x[i] = f(x[i])` for every element: compiled for AVX-512 where the processor has it (an
/// element-wise `f` such as [`exp_neg`] is then vectorised 16 lanes wide instead of 4), else for
/// the baseline. Either way each element gets the same value: no operation is fused or
/// reordered.
pub(crate) fn map_in_place<F: Fn(f32) -> f32>(x: &mut [f32], f: F) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the processor has AVX-512F (checked just now).
        #[allow(unsafe_code)]
        unsafe {
            avx512::map_in_place(x, f)
        };
        return;
    }
    x.iter_mut().for_each(|v| *v = f(*v));
}

/// Whether the processor has AVX-512F (detected once, at run time).
fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx512 {
    use std::arch::x86_64::*;

    use super::{PANEL, ROWS};

    /// [`super::Packed::gemm`] on panels, with AVX-512: per panel, `ROWS` rows of `a` at a time in 2 × `ROWS`
    /// accumulators, one broadcast of `a` and two loads of the panel per step of `k`.
    ///
    /// # Safety
    /// The processor has AVX-512F; `panels` are `b [k, n]`'s, `a` holds `m` rows of `k` at
    /// stride `lda`, `c` `m` rows of `n` at stride `ldc`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gemm(k: usize, n: usize, panels: &[f32], m: usize, a: &[f32], lda: usize, c: &mut [f32], ldc: usize, add: bool) {
        for (p, panel) in panels.chunks_exact(k * PANEL).enumerate() {
            let (j0, cols) = (p * PANEL, PANEL.min(n - p * PANEL));
            let mut i = 0;
            while i + ROWS <= m {
                // SAFETY: rows i..i + ROWS are within a and c (the caller's bounds)
                unsafe { rows::<ROWS>(panel, k, &a[i * lda..], lda, &mut c[i * ldc + j0..], ldc, cols, add) };
                i += ROWS;
            }
            let rest = m - i;
            if rest > 0 {
                let (a, c) = (&a[i * lda..], &mut c[i * ldc + j0..]);
                // SAFETY: as above, for the last `rest` rows
                unsafe {
                    match rest {
                        1 => rows::<1>(panel, k, a, lda, c, ldc, cols, add),
                        2 => rows::<2>(panel, k, a, lda, c, ldc, cols, add),
                        3 => rows::<3>(panel, k, a, lda, c, ldc, cols, add),
                        4 => rows::<4>(panel, k, a, lda, c, ldc, cols, add),
                        5 => rows::<5>(panel, k, a, lda, c, ldc, cols, add),
                        6 => rows::<6>(panel, k, a, lda, c, ldc, cols, add),
                        _ => rows::<7>(panel, k, a, lda, c, ldc, cols, add),
                    }
                }
            }
        }
    }

    /// [`super::map_in_place`] compiled for AVX-512.
    ///
    /// # Safety
    /// The processor has AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn map_in_place<F: Fn(f32) -> f32>(x: &mut [f32], f: F) {
        x.iter_mut().for_each(|v| *v = f(*v));
    }

    /// `R` rows of `c`'s panel columns (the first `cols` of them are real).
    ///
    /// # Safety
    /// AVX-512F; `a` holds `R` rows of `k` at stride `lda`, `c` `R` rows of `cols` at stride
    /// `ldc`, `panel` is `k × PANEL`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn rows<const R: usize>(panel: &[f32], k: usize, a: &[f32], lda: usize, c: &mut [f32], ldc: usize, cols: usize, add: bool) {
        debug_assert!(panel.len() == k * PANEL && a.len() >= (R - 1) * lda + k && c.len() >= (R - 1) * ldc + cols);
        let mut lo = [_mm512_setzero_ps(); R];
        let mut hi = [_mm512_setzero_ps(); R];
        let (pp, ap) = (panel.as_ptr(), a.as_ptr());
        for r in 0..k {
            // SAFETY: r < k, so the panel row and a's column r of each of the R rows are in bounds
            unsafe {
                let b0 = _mm512_loadu_ps(pp.add(r * PANEL));
                let b1 = _mm512_loadu_ps(pp.add(r * PANEL + 16));
                for q in 0..R {
                    let x = _mm512_set1_ps(*ap.add(q * lda + r));
                    lo[q] = _mm512_fmadd_ps(x, b0, lo[q]);
                    hi[q] = _mm512_fmadd_ps(x, b1, hi[q]);
                }
            }
        }
        // the panel's real columns: all 32, or a masked tail
        let mask = |from: usize| -> __mmask16 {
            let w = cols.saturating_sub(from).min(16);
            if w == 16 { 0xffff } else { ((1u32 << w) - 1) as __mmask16 }
        };
        let (m0, m1) = (mask(0), mask(16));
        let cp = c.as_mut_ptr();
        for q in 0..R {
            // SAFETY: the masks keep the stores (and loads) within the row's `cols` values
            unsafe {
                let (c0, c1) = (cp.add(q * ldc), cp.add(q * ldc + 16));
                let (mut v0, mut v1) = (lo[q], hi[q]);
                if add {
                    v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, c0));
                    v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, c1));
                }
                _mm512_mask_storeu_ps(c0, m0, v0);
                _mm512_mask_storeu_ps(c1, m1, v1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_is_the_sum_of_products_of_the_shorter_length() {
        for n in [0usize, 1, 7, 8, 9, 16, 23, 560] {
            let a: Vec<f32> = (0..n).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.25).collect();
            let b: Vec<f32> = (0..n + 3).map(|i| ((i * 13 % 7) as f32 - 3.0) * 0.5).collect();
            let want: f64 = a.iter().zip(&b).map(|(x, y)| f64::from(*x) * f64::from(*y)).sum();
            assert!((f64::from(dot(&a, &b)) - want).abs() < 1e-4, "{n}: {} against {want}", dot(&a, &b));
        }
    }

    fn reference(m: usize, k: usize, n: usize, a: &[f32], b: &[f32]) -> Vec<f32> {
        let mut c = vec![0.0f32; m * n];
        for i in 0..m {
            for r in 0..k {
                for j in 0..n {
                    c[i * n + j] += a[i * k + r] * b[r * n + j];
                }
            }
        }
        c
    }

    #[test]
    fn strided_layouts_equal_the_matrix_they_read() {
        let val = |i: usize| ((i * 7919 % 1000) as f32 / 500.0) - 1.0;
        for (m, k, n) in [(1, 1, 1), (5, 3, 40), (9, 64, 77), (8, 70, 64)] {
            // src holds b transposed, 5 floats apart, and b itself, at a row stride of n + 2
            let (rs, cs) = (n + 2, 1);
            let src: Vec<f32> = (0..k * rs).map(|i| val(i + 3)).collect();
            let b: Vec<f32> = (0..k * n).map(|i| src[(i / n) * rs + (i % n) * cs]).collect();
            let tsrc: Vec<f32> = (0..n * k * 5).map(|i| if i % 5 == 0 { b[(i / 5 % k) * n + i / 5 / k] } else { f32::NAN }).collect();
            let a: Vec<f32> = (0..m * k).map(val).collect();
            let want = reference(m, k, n, &a, &b);
            for panels in [false, has_avx512()] {
                for packed in
                    [Packed::strided_with_panels(&src, k, n, rs, cs, panels), Packed::strided_with_panels(&tsrc, k, n, 5, 5 * k, panels)]
                {
                    let mut c = vec![0.0f32; m * n];
                    packed.gemm(m, &a, k, &mut c, n, 0.0);
                    for (x, y) in c.iter().zip(&want) {
                        assert!((x - y).abs() < 1e-4 * k as f32, "{m}×{k}×{n}: {x} against {y}");
                    }
                }
            }
        }
    }

    #[test]
    fn packed_products_equal_plain_ones_at_every_edge() {
        let val = |i: usize| ((i * 7919 % 1000) as f32 / 500.0) - 1.0;
        for (m, k, n) in [(1, 1, 1), (3, 5, 7), (8, 16, 32), (9, 33, 65), (17, 40, 100), (50, 384, 96)] {
            let a: Vec<f32> = (0..m * k).map(val).collect();
            let b: Vec<f32> = (0..k * n).map(|i| val(i + 13)).collect();
            let want = reference(m, k, n, &a, &b);
            let tol = 1e-4 * k as f32;
            for panels in [false, has_avx512()] {
                let packed = Packed::with_panels(&b, k, n, panels);
                // overwritten, into a wider c (row stride n + 3), added to
                let ldc = n + 3;
                let mut c = vec![7.0f32; m * ldc];
                packed.gemm(m, &a, k, &mut c, ldc, 0.0);
                for i in 0..m {
                    for j in 0..n {
                        assert!((c[i * ldc + j] - want[i * n + j]).abs() < tol, "{m}×{k}×{n} at {i},{j}");
                    }
                    assert!(c[i * ldc + n..(i + 1) * ldc].iter().all(|&x| x == 7.0), "wrote past the row");
                }
                packed.gemm(m, &a, k, &mut c, ldc, 1.0);
                for i in 0..m {
                    for j in 0..n {
                        assert!((c[i * ldc + j] - 2.0 * want[i * n + j]).abs() < 2.0 * tol);
                    }
                }
            }
        }
    }
}
