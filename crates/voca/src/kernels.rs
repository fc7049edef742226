//! Small numeric kernels the directly computed networks share: a strided matrix product on
//! ndarray's (matrixmultiply's packed kernels) and an `e^x` that vectorises.

use ndarray::linalg::general_mat_mul;
use ndarray::{ArrayView2, ArrayViewMut2, ShapeBuilder};

/// `c = a · b + beta · c` for row-major `a [m, k]`, `b [k, n]`, `c [m, n]` with the given row
/// strides (ndarray hands it to matrixmultiply's packed kernels).
pub(crate) fn gemm(m: usize, k: usize, n: usize, a: &[f32], lda: usize, b: &[f32], ldb: usize, c: &mut [f32], ldc: usize, beta: f32) {
    let a = ArrayView2::from_shape((m, k).strides((lda, 1)), a).expect("a fits");
    let b = ArrayView2::from_shape((k, n).strides((ldb, 1)), b).expect("b fits");
    let mut c = ArrayViewMut2::from_shape((m, n).strides((ldc, 1)), c).expect("c fits");
    general_mat_mul(1.0, &a, &b, beta, &mut c);
}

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
