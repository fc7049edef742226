//! Whisper's encoder computed directly: the graph [`super::whisper_convert`] writes, evaluated
//! layer by layer with matrix products on weights packed once at load ([`Packed`], AVX-512 where
//! the processor has it; the attention's products of two computed matrices on ndarray's, on
//! `matrixmultiply`, which picks its kernels at run time) instead of a general ONNX runtime.
//!
//! The encoder is one fixed graph, so its weights are read from the converted ONNX file by name
//! (the initialisers `conv1.w`, `l0.q.w`, …, `features.gamma`, stored as f32 or f16) and the
//! computation is written out once: two GELU convolutions as matrix products over shifted copies
//! of their input, four pre-norm transformer blocks (query, key and value in one product, each
//! head's scores and context as products over strided views), a final layer norm. One thread,
//! as the tract plan it replaces. [`super::WhisperEncoder`] uses it whenever the file is such a
//! graph and falls back to tract otherwise; the tests hold both to the same output.

use ndarray::Array2;

use crate::kernels::{Packed, exp_neg};
use crate::net::onnx::initializer_f32;
use crate::net::pb;

/// Attention scores computed at once, floats (512 kB: a block of queries' scores against every
/// key stays within a core's L2 cache, where a whole 30 s chunk's `t × t` would not).
const SCORE_BLOCK: usize = 128 * 1024;

/// Why a file is not an encoder this module computes (the caller falls back to tract).
pub(crate) type NotNative = String;

struct Block {
    ln1: (Vec<f32>, Vec<f32>),
    /// `[width, 3 · width]`: query (scale folded in), key and value projections side by side
    /// (the products' right-hand matrices are packed once, at load).
    qkv_w: Packed,
    qkv_b: Vec<f32>,
    out_w: Packed,
    out_b: Vec<f32>,
    ln2: (Vec<f32>, Vec<f32>),
    fc1_w: Packed,
    fc1_b: Vec<f32>,
    fc2_w: Packed,
    fc2_b: Vec<f32>,
}

/// The encoder's weights, laid out for the products below.
pub(crate) struct NativeWhisper {
    n_mels: usize,
    width: usize,
    heads: usize,
    positions: usize,
    /// `[n_mels · 3, width]`, row `c · 3 + k`.
    conv1_w: Packed,
    conv1_b: Vec<f32>,
    /// `[3 · width, width]`, row `k · width + c`.
    conv2_w: Packed,
    conv2_b: Vec<f32>,
    pos: Vec<f32>,
    blocks: Vec<Block>,
    ln_f: (Vec<f32>, Vec<f32>),
}

impl NativeWhisper {
    /// Reads the weights of a graph written by `whisper_encoder_onnx`; `Err` says why the file
    /// is not one.
    pub(crate) fn from_proto(proto: &pb::ModelProto, meta: &std::collections::BTreeMap<String, String>) -> Result<Self, NotNative> {
        let num = |key: &str| -> Result<usize, NotNative> {
            meta.get(key).and_then(|v| v.parse().ok()).ok_or_else(|| format!("no {key} metadata"))
        };
        let (width, heads, layers) = (num("voca.encoder.dim")?, num("voca.encoder.heads")?, num("voca.encoder.layers")?);
        if heads == 0 || width % heads != 0 {
            return Err(format!("{heads} heads do not divide width {width}"));
        }
        let get = |name: &str| initializer_f32(proto, name).ok_or_else(|| format!("no initialiser {name}"));
        let take = |name: &str, shape: &[usize]| -> Result<Vec<f32>, NotNative> {
            let (dims, values) = get(name)?;
            if dims != shape {
                return Err(format!("{name} has shape {dims:?}, not {shape:?}"));
            }
            Ok(values)
        };
        let (conv1, c1) = get("conv1.w")?;
        let [w1, n_mels, 3] = conv1[..] else { return Err(format!("conv1.w has shape {conv1:?}")) };
        if w1 != width {
            return Err(format!("conv1.w has {w1} filters, the metadata says width {width}"));
        }
        let (pos_dims, pos) = get("positions")?;
        let [positions, pw] = pos_dims[..] else { return Err(format!("positions has shape {pos_dims:?}")) };
        if pw != width {
            return Err(format!("positions has shape {pos_dims:?}, not [P, {width}]"));
        }
        if initializer_f32(proto, &format!("l{layers}.ln1.gamma")).is_some() {
            return Err(format!("more blocks than the {layers} the metadata says"));
        }
        let mut conv1_w = vec![0.0; n_mels * 3 * width];
        for o in 0..width {
            for c in 0..n_mels {
                for k in 0..3 {
                    conv1_w[(c * 3 + k) * width + o] = c1[(o * n_mels + c) * 3 + k];
                }
            }
        }
        let c2 = take("conv2.w", &[width, width, 3])?;
        let mut conv2_w = vec![0.0; 3 * width * width];
        for o in 0..width {
            for c in 0..width {
                for k in 0..3 {
                    conv2_w[(k * width + c) * width + o] = c2[(o * width + c) * 3 + k];
                }
            }
        }
        let conv1_b = take("conv1.b", &[width])?;
        let conv2_b = take("conv2.b", &[width])?;
        let mut blocks = Vec::with_capacity(layers);
        for l in 0..layers {
            let n = format!("l{l}");
            let ln = |name: &str| -> Result<(Vec<f32>, Vec<f32>), NotNative> {
                Ok((take(&format!("{n}.{name}.gamma"), &[width])?, take(&format!("{n}.{name}.beta"), &[width])?))
            };
            let (ln1, ln2) = (ln("ln1")?, ln("ln2")?);
            let mut qkv_w = vec![0.0; width * 3 * width];
            let mut qkv_b = Vec::with_capacity(3 * width);
            for (j, t) in ["q", "k", "v"].iter().enumerate() {
                let wt = take(&format!("{n}.{t}.w"), &[width, width])?;
                for r in 0..width {
                    qkv_w[r * 3 * width + j * width..r * 3 * width + (j + 1) * width].copy_from_slice(&wt[r * width..(r + 1) * width]);
                }
                qkv_b.extend(take(&format!("{n}.{t}.b"), &[width])?);
            }
            blocks.push(Block {
                ln1,
                qkv_w: Packed::new(&qkv_w, width, 3 * width),
                qkv_b,
                out_w: Packed::new(&take(&format!("{n}.attn_out.w"), &[width, width])?, width, width),
                out_b: take(&format!("{n}.attn_out.b"), &[width])?,
                ln2,
                fc1_w: Packed::new(&take(&format!("{n}.fc1.w"), &[width, 4 * width])?, width, 4 * width),
                fc1_b: take(&format!("{n}.fc1.b"), &[4 * width])?,
                fc2_w: Packed::new(&take(&format!("{n}.fc2.w"), &[4 * width, width])?, 4 * width, width),
                fc2_b: take(&format!("{n}.fc2.b"), &[width])?,
            });
        }
        let ln_f = (take("features.gamma", &[width])?, take("features.beta", &[width])?);
        let (conv1_w, conv2_w) = (Packed::new(&conv1_w, n_mels * 3, width), Packed::new(&conv2_w, 3 * width, width));
        Ok(NativeWhisper { n_mels, width, heads, positions, conv1_w, conv1_b, conv2_w, conv2_b, pos, blocks, ln_f })
    }

    /// Encoder positions: the longest output it computes.
    pub(crate) fn positions(&self) -> usize {
        self.positions
    }

    /// Mel bands the first convolution reads.
    pub(crate) fn n_mels(&self) -> usize {
        self.n_mels
    }

    /// Encodes a log-mel `[n_mels, M]` (M ≥ 1, `ceil(M / 2)` ≤ the position count):
    /// `[ceil(M / 2), width]`.
    pub(crate) fn encode(&self, mel: &Array2<f32>) -> Array2<f32> {
        let (nm, m, w) = (self.n_mels, mel.ncols(), self.width);
        assert_eq!(mel.nrows(), nm, "log-mel bands");
        let t = m.div_ceil(2);
        assert!(m > 0 && t <= self.positions, "log-mel of {m} frames");
        let mel = mel.as_standard_layout();
        let mel = mel.as_slice().expect("standard layout");

        // conv1 (kernel 3, padding 1) as [M, n_mels·3] × [n_mels·3, width]
        let k1 = nm * 3;
        let mut cols = vec![0.0f32; m * k1];
        for c in 0..nm {
            let row = &mel[c * m..(c + 1) * m];
            for i in 0..m {
                let dst = &mut cols[i * k1 + c * 3..i * k1 + c * 3 + 3];
                dst[0] = if i > 0 { row[i - 1] } else { 0.0 };
                dst[1] = row[i];
                dst[2] = if i + 1 < m { row[i + 1] } else { 0.0 };
            }
        }
        let mut h1 = bias_rows(&self.conv1_b, m);
        self.conv1_w.gemm(m, &cols, k1, &mut h1, w, 1.0);
        gelu(&mut h1);

        // conv2 (kernel 3, stride 2, padding 1): row t reads h1 rows 2t-1, 2t, 2t+1
        let k2 = 3 * w;
        let mut cols = vec![0.0f32; t * k2];
        for i in 0..t {
            for k in 0..3 {
                let src = (2 * i + k) as isize - 1;
                if src >= 0 && (src as usize) < m {
                    let s = src as usize;
                    cols[i * k2 + k * w..i * k2 + (k + 1) * w].copy_from_slice(&h1[s * w..(s + 1) * w]);
                }
            }
        }
        let mut x = bias_rows(&self.conv2_b, t);
        self.conv2_w.gemm(t, &cols, k2, &mut x, w, 1.0);
        gelu(&mut x);
        for (xi, pi) in x.iter_mut().zip(&self.pos[..t * w]) {
            *xi += pi;
        }

        let dh = w / self.heads;
        let mut h = vec![0.0f32; t * w];
        let mut qkv = vec![0.0f32; t * 3 * w];
        // the scores of one block of queries at a time, so that they stay in the core's cache
        // (a whole 30 s chunk's `t × t` would not)
        let block = (SCORE_BLOCK / t / 16 * 16).clamp(16, 512).min(t);
        let mut scores = vec![0.0f32; block * t];
        let mut ctx = vec![0.0f32; t * w];
        let mut ff = vec![0.0f32; t * 4 * w];
        for b in &self.blocks {
            layer_norm(&x, &mut h, w, &b.ln1);
            fill_rows(&mut qkv, &b.qkv_b);
            b.qkv_w.gemm(t, &h, w, &mut qkv, 3 * w, 1.0);
            for hd in 0..self.heads {
                // the head's keys (seen as Kᵀ, [dh, t]) and values ([t, dh]) laid out once for
                // all its query blocks
                let kt = Packed::strided(&qkv[w + hd * dh..], dh, t, 1, 3 * w);
                let vp = Packed::strided(&qkv[2 * w + hd * dh..], t, dh, 3 * w, 1);
                for r0 in (0..t).step_by(block) {
                    let rows = block.min(t - r0);
                    let scores = &mut scores[..rows * t];
                    // scores = Q Kᵀ (the query carries 1/√dh)
                    kt.gemm(rows, &qkv[r0 * 3 * w + hd * dh..], 3 * w, scores, t, 0.0);
                    for row in scores.chunks_exact_mut(t) {
                        softmax(row);
                    }
                    vp.gemm(rows, scores, t, &mut ctx[r0 * w + hd * dh..], w, 0.0);
                }
            }
            // x += ctx · Wo + bo
            add_rows(&mut x, &b.out_b);
            b.out_w.gemm(t, &ctx, w, &mut x, w, 1.0);
            layer_norm(&x, &mut h, w, &b.ln2);
            fill_rows(&mut ff, &b.fc1_b);
            b.fc1_w.gemm(t, &h, w, &mut ff, 4 * w, 1.0);
            gelu(&mut ff);
            add_rows(&mut x, &b.fc2_b);
            b.fc2_w.gemm(t, &ff, 4 * w, &mut x, w, 1.0);
        }
        layer_norm(&x, &mut h, w, &self.ln_f);
        Array2::from_shape_vec((t, w), h).expect("t × width")
    }
}

/// Runs `$body` (an `#[inline(always)]` function over a slice) compiled for AVX-512 or AVX2 +
/// FMA where the processor has them (detected once, at run time), so that its loops run 16 or 8
/// lanes wide; elsewhere as compiled for the target.
macro_rules! simd {
    ($avx512:ident, $avx2:ident, $body:ident, $v:expr) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx512f")]
            fn $avx512(v: &mut [f32]) {
                $body(v)
            }
            #[target_feature(enable = "avx2,fma")]
            fn $avx2(v: &mut [f32]) {
                $body(v)
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the processor has AVX-512F (checked above).
                #[allow(unsafe_code)]
                return unsafe { $avx512($v) };
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the processor has AVX2 and FMA (checked above).
                #[allow(unsafe_code)]
                return unsafe { $avx2($v) };
            }
        }
        $body($v)
    }};
}

fn bias_rows(bias: &[f32], rows: usize) -> Vec<f32> {
    let mut v = vec![0.0; rows * bias.len()];
    fill_rows(&mut v, bias);
    v
}

fn fill_rows(v: &mut [f32], bias: &[f32]) {
    for row in v.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

fn add_rows(v: &mut [f32], bias: &[f32]) {
    for row in v.chunks_exact_mut(bias.len()) {
        for (x, b) in row.iter_mut().zip(bias) {
            *x += b;
        }
    }
}

/// ONNX `LayerNormalization` over each row (epsilon 1e-5, as the converter writes it).
fn layer_norm(x: &[f32], out: &mut [f32], w: usize, (gamma, beta): &(Vec<f32>, Vec<f32>)) {
    for (row, o) in x.chunks_exact(w).zip(out.chunks_exact_mut(w)) {
        let mean = sum8(row) / w as f32;
        for (o, &v) in o.iter_mut().zip(row) {
            *o = (v - mean) * (v - mean);
        }
        let var = sum8(o) / w as f32;
        let inv = 1.0 / (var + 1e-5).sqrt();
        for (((o, &v), &g), &b) in o.iter_mut().zip(row).zip(gamma).zip(beta) {
            *o = (v - mean) * inv * g + b;
        }
    }
}

/// A sum in eight lanes, so that it vectorises.
fn sum8(v: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = v.chunks_exact(8);
    let tail: f32 = chunks.remainder().iter().sum();
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a += x;
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// A maximum in eight lanes.
fn max8(v: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; 8];
    let chunks = v.chunks_exact(8);
    let tail = chunks.remainder().iter().copied().fold(f32::NEG_INFINITY, f32::max);
    for c in chunks {
        for (a, &x) in acc.iter_mut().zip(c) {
            *a = if x > *a { x } else { *a };
        }
    }
    acc.iter().copied().fold(tail, f32::max)
}

fn softmax(row: &mut [f32]) {
    simd!(softmax_avx512, softmax_avx2, softmax_lanes, row);
}

#[inline(always)]
fn softmax_lanes(row: &mut [f32]) {
    let max = max8(row);
    for v in row.iter_mut() {
        *v = exp_neg(*v - max);
    }
    let inv = 1.0 / sum8(row);
    for v in row.iter_mut() {
        *v *= inv;
    }
}

/// Exact GELU, `0.5 · x · (1 + erf(x / √2))`, with erf by Abramowitz & Stegun 7.1.26 (absolute
/// error below 1.5e-7).
fn gelu(v: &mut [f32]) {
    simd!(gelu_avx512, gelu_avx2, gelu_lanes, v);
}

#[inline(always)]
fn gelu_lanes(v: &mut [f32]) {
    for x in v.iter_mut() {
        let z = *x * std::f32::consts::FRAC_1_SQRT_2;
        let a = z.abs();
        let t = 1.0 / (1.0 + 0.327_591_1 * a);
        let poly = ((((1.061_405_4 * t - 1.453_152_1) * t + 1.421_413_8) * t - 0.284_496_74) * t + 0.254_829_6) * t;
        let erf_abs = 1.0 - poly * exp_neg(-a * a);
        let erf = erf_abs.copysign(z);
        *x = 0.5 * *x * (1.0 + erf);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_erf_are_accurate() {
        for i in 0..=8700 {
            let x = -(i as f32) / 100.0;
            let (ours, exact) = (exp_neg(x), (x as f64).exp());
            assert!(((ours as f64 - exact) / exact).abs() < 1e-6, "exp({x}): {ours} vs {exact}");
        }
        assert!(exp_neg(-200.0) < 1e-37 && exp_neg(0.0) == 1.0);
        for i in -600..=600 {
            let x = i as f32 / 100.0;
            let mut v = [x];
            gelu(&mut v);
            let exact = 0.5 * x as f64 * (1.0 + libm_erf(x as f64 / std::f64::consts::SQRT_2));
            assert!((v[0] as f64 - exact).abs() < 1e-6 * (1.0 + x.abs() as f64), "gelu({x}): {} vs {exact}", v[0]);
        }
    }

    /// erf by its Taylor series (|x| ≤ 3) or its continued fraction, in f64: a reference only.
    fn libm_erf(x: f64) -> f64 {
        if x.abs() > 4.5 {
            return x.signum();
        }
        let mut sum = 0.0;
        let mut term = x;
        for n in 0..200 {
            sum += term / (2 * n + 1) as f64;
            term *= -x * x / (n + 1) as f64;
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    }

    #[test]
    fn softmax_rows_sum_to_one() {
        let mut row: Vec<f32> = (0..50).map(|i| (i as f32 * 0.37).sin() * 20.0).collect();
        let reference: Vec<f64> = {
            let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
            let e: Vec<f64> = row.iter().map(|&v| (v as f64 - m).exp()).collect();
            let s: f64 = e.iter().sum();
            e.iter().map(|v| v / s).collect()
        };
        softmax(&mut row);
        for (a, b) in row.iter().zip(&reference) {
            assert!((*a as f64 - b).abs() < 1e-6);
        }
    }
}
