//! The VOCA network computed directly from its weights, for all 8 styles of many windows at
//! once: what the runtime graph of [`VocaWeights::to_styles_onnx`] computes, with the first
//! convolution's feature part shared between overlapping windows.
//!
//! Every window is 16 rows of the 60 fps features, and window `j + 1` is window `j` moved by one
//! row, so the first convolution's products with a row's features are the same in every window
//! that holds the row. They are computed once per row (`[rows, D] · [D, 3 · filters]`, the three
//! taps side by side) and summed per window and position; rows outside the clip are the zero
//! padding after batch norm (its shift), and a window's own padding row is zero, as in the graph.
//! The style's part of the first convolution and of FC 1 are per-style tables, as in the graph;
//! the later convolutions are matrix products over each position's three input rows.
//!
//! A network whose convolutions do not read the style (its first convolution's style weights
//! zero, [`VocaWeights::convs_read_style`]: a live model distilled with the style in FC 1 only)
//! runs its convolutions and FC 1's product once per window for all the styles asked for; each
//! style adds its own FC 1 bias, then its tanh and FC 2. Its codes of one style are the same
//! whether computed alone or beside others.

use ndarray::{Array3, ArrayViewMut3};

use super::graph::{ConvLayer, VocaWeights};
use super::windows::{FrameWindows, window_start};
use crate::kernels::{self, Packed};
use crate::{CODE_DIM, NUM_STYLES, WINDOW};

/// Frames a call of [`NativeNetwork::codes`] computes together.
const BLOCK: usize = 128;

// [`NativeNetwork::shared_conv_stack`]'s row offsets are those of a 16-row window
const _: () = assert!(WINDOW == 16);

/// A convolution (kernel 3, stride 2, a zero row after the window) as `[3 · in, out]`, row
/// `tap · in + i`.
struct Conv {
    out: usize,
    inp: usize,
    w: Packed,
    bias: Vec<f32>,
}

impl Conv {
    fn new(c: &ConvLayer, inputs: std::ops::Range<usize>) -> Self {
        let (o, ci) = (c.out_channels, c.in_channels);
        let n = inputs.len();
        let mut w = vec![0.0; 3 * n * o];
        for tap in 0..3 {
            for (i, src) in inputs.clone().enumerate() {
                for oo in 0..o {
                    w[(tap * n + i) * o + oo] = c.weight[(oo * ci + src) * 3 + tap];
                }
            }
        }
        Conv { out: o, inp: n, w: Packed::new(&w, 3 * n, o), bias: c.bias.clone() }
    }

    /// The outputs `[rows, out]` (ReLU applied) of input rows laid out as `[rows, 3 · in]`,
    /// each a position's three taps side by side.
    fn apply(&self, cols: &[f32], rows: usize) -> Vec<f32> {
        let (ci, co) = (self.inp, self.out);
        let mut y = vec![0.0f32; rows * co];
        for row in y.chunks_exact_mut(co) {
            row.copy_from_slice(&self.bias);
        }
        self.w.gemm(rows, cols, 3 * ci, &mut y, co, 1.0);
        y.iter_mut().for_each(|v| *v = v.max(0.0));
        y
    }

    /// `x [batch, len, in]` → `[batch, ceil(len / 2), out]`, ReLU applied.
    fn forward(&self, x: &[f32], batch: usize, len: usize) -> Vec<f32> {
        let ci = self.inp;
        let half = len.div_ceil(2);
        let mut cols = vec![0.0f32; batch * half * 3 * ci];
        for b in 0..batch {
            for p in 0..half {
                let dst = &mut cols[(b * half + p) * 3 * ci..(b * half + p + 1) * 3 * ci];
                for tap in 0..3 {
                    let r = 2 * p + tap;
                    if r < len {
                        dst[tap * ci..(tap + 1) * ci].copy_from_slice(&x[(b * len + r) * ci..(b * len + r + 1) * ci]);
                    }
                }
            }
        }
        self.apply(&cols, batch * half)
    }
}

/// The network's weights laid out for [`NativeNetwork::codes`].
pub(crate) struct NativeNetwork {
    dim: usize,
    ahead: usize,
    /// Batch norm as `x · scale + shift`.
    scale: Vec<f32>,
    shift: Vec<f32>,
    /// The first convolution's feature part, `[D, 3 · filters]`, column `tap · filters + o`.
    conv1x: Packed,
    /// Its taps on a row outside the clip (the zero padding, batch-normed): `shift · conv1x`.
    outside: Vec<f32>,
    filters1: usize,
    /// `[style, position, filters]`: bias plus the style channel's taps inside the window.
    conv1_table: Vec<f32>,
    /// The convolutions ignore the style: computed once for every style asked for.
    shared_convs: bool,
    convs: Vec<Conv>,
    /// FC 1 on the last convolution, `[c4, units]`, and its per-style bias `[style, units]`.
    fc1: Packed,
    fc1_table: Vec<f32>,
    units: usize,
    c4: usize,
    /// FC 2 `[units, 50]` and its bias.
    fc2: Packed,
    fc2_b: Vec<f32>,
}

impl NativeNetwork {
    pub(crate) fn new(w: &VocaWeights) -> Self {
        let d = w.meta.feature_dim;
        let c1 = &w.conv[0];
        let (o1, cin) = (c1.out_channels, c1.in_channels);
        let (scale, shift) = w.bn_affine();
        let mut conv1x = vec![0.0; d * 3 * o1];
        for i in 0..d {
            for tap in 0..3 {
                for o in 0..o1 {
                    conv1x[i * 3 * o1 + tap * o1 + o] = c1.weight[(o * cin + i) * 3 + tap];
                }
            }
        }
        let conv1x = Packed::new(&conv1x, d, 3 * o1);
        let mut outside = vec![0.0f32; 3 * o1];
        conv1x.gemm(1, &shift, d, &mut outside, 3 * o1, 0.0);
        let conv1_table = w.conv1_style_table();
        let convs = w.conv[1..].iter().map(|c| Conv::new(c, 0..c.in_channels)).collect();
        let (c4, units) = (w.meta.widths.conv[3], w.meta.widths.fc1);
        let fin = w.fc1.in_features;
        let fc1: Vec<f32> = (0..c4).flat_map(|i| (0..units).map(move |o| (o, i))).map(|(o, i)| w.fc1.weight[o * fin + i]).collect();
        let fc1_table = (0..NUM_STYLES)
            .flat_map(|k| (0..units).map(move |o| (k, o)))
            .map(|(k, o)| w.fc1.bias[o] + w.fc1.weight[o * fin + c4 + k])
            .collect();
        let fc2: Vec<f32> = (0..units).flat_map(|i| (0..CODE_DIM).map(move |o| (o, i))).map(|(o, i)| w.fc2.weight[o * units + i]).collect();
        NativeNetwork {
            dim: d,
            ahead: w.meta.window_ahead,
            scale,
            shift,
            conv1x,
            outside,
            filters1: o1,
            conv1_table,
            shared_convs: !w.convs_read_style(),
            convs,
            fc1: Packed::new(&fc1, c4, units),
            fc1_table,
            units,
            c4,
            fc2: Packed::new(&fc2, units, CODE_DIM),
            fc2_b: w.fc2.bias.clone(),
        }
    }

    /// The codes `[frames.len(), 8, 50]` of the windows of `frames`, for the styles in `styles`
    /// (indices below 8); the other styles' codes are left zero. The first convolution's feature
    /// part is shared by every style, the later layers run once per window and style asked for
    /// (the convolutions and FC 1's product once per window, when they ignore the style).
    ///
    /// A long range is computed a block of frames at a time, so that the layers' intermediate
    /// products stay small and warm in the cache; a frame's code is the same in any block.
    pub(crate) fn codes(&self, windows: &FrameWindows, frames: std::ops::Range<usize>, styles: &[usize]) -> Array3<f32> {
        let mut out = Array3::zeros((frames.len(), NUM_STYLES, CODE_DIM));
        if styles.is_empty() {
            return out;
        }
        for b0 in (frames.start..frames.end).step_by(BLOCK) {
            let b1 = (b0 + BLOCK).min(frames.end);
            let dst = out.slice_mut(ndarray::s![b0 - frames.start..b1 - frames.start, .., ..]);
            self.codes_block(windows, b0..b1, styles, dst);
        }
        out
    }

    /// [`NativeNetwork::codes`] of one block of frames, into `out` (`[frames.len(), 8, 50]`,
    /// zero).
    fn codes_block(&self, windows: &FrameWindows, frames: std::ops::Range<usize>, styles: &[usize], mut out: ArrayViewMut3<f32>) {
        let (d, o1) = (self.dim, self.filters1);
        let n = windows.len() as isize;
        let f = frames.len();
        let ns = styles.len();
        debug_assert!(styles.iter().all(|&k| k < NUM_STYLES), "style index past {NUM_STYLES}: {styles:?}");
        // the clip rows any of these windows reads, batch-normed, times the first convolution
        let first = window_start(frames.start, self.ahead);
        let last = window_start(frames.end - 1, self.ahead) + WINDOW as isize; // exclusive
        let (r0, r1) = (first.clamp(0, n) as usize, last.clamp(0, n) as usize);
        let rows = r1 - r0;
        let mut taps = vec![0.0f32; rows.max(1) * 3 * o1];
        if rows > 0 {
            let mut bn = vec![0.0f32; rows * d];
            for (r, dst) in bn.chunks_exact_mut(d).enumerate() {
                let src = windows.frames.row(r0 + r);
                for (((x, &s), &sc), &sh) in dst.iter_mut().zip(src.iter()).zip(&self.scale).zip(&self.shift) {
                    *x = s * sc + sh;
                }
            }
            self.conv1x.gemm(rows, &bn, d, &mut taps, 3 * o1, 0.0);
        }
        let tap_row = |row: isize, tap: usize| -> &[f32] {
            let v = if row >= r0 as isize && row < r1 as isize { &taps[(row as usize - r0) * 3 * o1..] } else { &self.outside[..] };
            &v[tap * o1..(tap + 1) * o1]
        };
        // conv 1 and the later convolutions: [f · cs, c4], cs the styles they run for
        let (x, cs) = if self.shared_convs {
            (self.shared_conv_stack(&tap_row, window_start(frames.start, self.ahead), f, styles[0]), 1)
        } else {
            (self.conv_stack(&tap_row, frames.clone(), styles), ns)
        };
        debug_assert_eq!(x.len(), f * cs * self.c4);
        // FC 1 (tanh) with the style's bias, FC 2
        let (batch, units) = (f * ns, self.units);
        let mut h = vec![0.0f32; batch * units];
        if self.shared_convs {
            // one product per window, each style's bias added to it
            let mut product = vec![0.0f32; f * units];
            self.fc1.gemm(f, &x, self.c4, &mut product, units, 0.0);
            for (s, row) in h.chunks_exact_mut(units).enumerate() {
                let (fi, k) = (s / ns, styles[s % ns]);
                let p = &product[fi * units..(fi + 1) * units];
                for ((v, &a), &b) in row.iter_mut().zip(p).zip(&self.fc1_table[k * units..(k + 1) * units]) {
                    *v = a + b;
                }
            }
        } else {
            for (s, row) in h.chunks_exact_mut(units).enumerate() {
                let k = styles[s % ns];
                row.copy_from_slice(&self.fc1_table[k * units..(k + 1) * units]);
            }
            self.fc1.gemm(batch, &x, self.c4, &mut h, units, 1.0);
        }
        kernels::map_in_place(&mut h, tanh);
        let fc2 = |codes: &mut [f32]| {
            for row in codes.chunks_exact_mut(CODE_DIM) {
                row.copy_from_slice(&self.fc2_b);
            }
            self.fc2.gemm(batch, &h, self.units, codes, CODE_DIM, 1.0);
        };
        if is_every_style(styles)
            && let Some(dst) = out.as_slice_mut()
        {
            fc2(dst);
            return;
        }
        let mut codes = vec![0.0f32; batch * CODE_DIM];
        fc2(&mut codes);
        for (b, code) in codes.chunks_exact(CODE_DIM).enumerate() {
            let (fi, k) = (b / ns, styles[b % ns]);
            out.slice_mut(ndarray::s![fi, k, ..]).assign(&ndarray::ArrayView1::from(code));
        }
    }
}

impl NativeNetwork {
    /// The convolutions of each window of `frames` and style of `styles`: `[f · ns, c4]`.
    fn conv_stack<'a>(&self, tap_row: &impl Fn(isize, usize) -> &'a [f32], frames: std::ops::Range<usize>, styles: &[usize]) -> Vec<f32> {
        let (o1, l1, ns) = (self.filters1, WINDOW / 2, styles.len());
        let mut x = vec![0.0f32; frames.len() * ns * l1 * o1];
        let mut shared = vec![0.0f32; l1 * o1];
        for (fi, j) in frames.clone().enumerate() {
            // the taps inside the window (the last position has two: then the padding), summed
            // once for every style
            let start = window_start(j, self.ahead);
            for (p, dst) in shared.chunks_exact_mut(o1).enumerate() {
                conv1_taps(tap_row, start + 2 * p as isize, (WINDOW - 2 * p).min(3), dst);
            }
            for (si, &k) in styles.iter().enumerate() {
                let dst = &mut x[(fi * ns + si) * l1 * o1..(fi * ns + si + 1) * l1 * o1];
                for ((a, &s), &t) in dst.iter_mut().zip(&shared).zip(&self.conv1_table[k * l1 * o1..(k + 1) * l1 * o1]) {
                    *a = (s + t).max(0.0);
                }
            }
        }
        let mut len = l1;
        for c in &self.convs {
            x = c.forward(&x, frames.len() * ns, len);
            len = len.div_ceil(2);
        }
        x
    }

    /// [`NativeNetwork::conv_stack`] of `f` consecutive windows from the one starting at clip
    /// row `s0`, when the convolutions ignore the style (as style `k`'s, any style's): `[f, c4]`.
    ///
    /// A window's conv 1 positions 0…6 are one function of the clip row they start at, `C1(r)`,
    /// and its last (beside the padding) `E1(r)`; so its conv 2 positions 0…2 are `C2(s)`,
    /// `C2(s + 4)`, `C2(s + 8)` of its start `s` and its last `E2(s)`. Neighbouring windows share
    /// `C1` and `C2`, computed once per row (`f + 12` and `f + 8` of them against `8 f` and `4 f`),
    /// each exactly as [`NativeNetwork::conv_stack`] computes it.
    /// (The row offsets 8, 12 and 14 are those of a 16-row window.)
    fn shared_conv_stack<'a>(&self, tap_row: &impl Fn(isize, usize) -> &'a [f32], s0: isize, f: usize, k: usize) -> Vec<f32> {
        let (o1, l1) = (self.filters1, WINDOW / 2);
        let Some((conv2, rest)) = self.convs.split_first() else { unreachable!("four convolutions") };
        let table = |p: usize| &self.conv1_table[(k * l1 + p) * o1..(k * l1 + p + 1) * o1];
        let mut c1 = vec![0.0f32; (f + 12) * o1];
        for (i, dst) in c1.chunks_exact_mut(o1).enumerate() {
            conv1_at(tap_row, s0 + i as isize, 3, table(0), dst);
        }
        // conv 2 on [C1(r), C1(r + 2), C1(r + 4)], and on [C1(s + 12), E1(s + 14), padding]
        let mut cols = vec![0.0f32; (f + 8) * 3 * o1];
        for (i, dst) in cols.chunks_exact_mut(3 * o1).enumerate() {
            for tap in 0..3 {
                dst[tap * o1..(tap + 1) * o1].copy_from_slice(&c1[(i + 2 * tap) * o1..(i + 2 * tap + 1) * o1]);
            }
        }
        let c2 = conv2.apply(&cols, f + 8);
        let mut edge = vec![0.0f32; f * 3 * o1];
        for (i, dst) in edge.chunks_exact_mut(3 * o1).enumerate() {
            dst[..o1].copy_from_slice(&c1[(i + 12) * o1..(i + 13) * o1]);
            conv1_at(tap_row, s0 + (i + 14) as isize, 2, table(l1 - 1), &mut dst[o1..2 * o1]);
        }
        let e2 = conv2.apply(&edge, f);
        let o2 = conv2.out;
        let mut x = vec![0.0f32; f * 4 * o2];
        for (i, dst) in x.chunks_exact_mut(4 * o2).enumerate() {
            for q in 0..3 {
                dst[q * o2..(q + 1) * o2].copy_from_slice(&c2[(i + 4 * q) * o2..(i + 4 * q + 1) * o2]);
            }
            dst[3 * o2..].copy_from_slice(&e2[i * o2..(i + 1) * o2]);
        }
        let mut len = l1.div_ceil(2);
        for c in rest {
            x = c.forward(&x, f, len);
            len = len.div_ceil(2);
        }
        x
    }
}

/// Conv 1's output at one position from the first convolution's products with the clip's
/// rows: `relu(Σ taps + table)` over the position's first `taps` rows from `row`.
fn conv1_at<'a>(tap_row: &impl Fn(isize, usize) -> &'a [f32], row: isize, taps: usize, table: &[f32], dst: &mut [f32]) {
    conv1_taps(tap_row, row, taps, dst);
    for (a, &t) in dst.iter_mut().zip(table) {
        *a = (*a + t).max(0.0);
    }
}

/// The sum of the first convolution's products with `taps` clip rows from `row`, tap 0 on
/// `row`, tap 1 on the next, …, into `dst`.
fn conv1_taps<'a>(tap_row: &impl Fn(isize, usize) -> &'a [f32], row: isize, taps: usize, dst: &mut [f32]) {
    dst.fill(0.0);
    for tap in 0..taps {
        for (a, b) in dst.iter_mut().zip(tap_row(row + tap as isize, tap)) {
            *a += b;
        }
    }
}

/// Whether `styles` is every style, in order (what a clip of all 8 styles is computed for).
pub(crate) fn is_every_style(styles: &[usize]) -> bool {
    styles.iter().copied().eq(0..NUM_STYLES)
}

/// tanh through `e^{-2|x|}` (absolute error about 1e-7).
#[inline(always)]
fn tanh(x: f32) -> f32 {
    let e = kernels::exp_neg(-2.0 * x.abs());
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

#[cfg(test)]
mod tests {
    use super::super::{FrameWindows, ModelMeta, StyleMix, VocaModel, VocaWeights, Widths};
    use crate::net::onnx::Precision;

    #[test]
    fn convolutions_that_ignore_the_style_are_shared_and_each_frame_keeps_its_code() {
        // the live model's shape with its first convolution's style weights cleared (a network
        // distilled with the style in FC 1 only); the comparison with tract is in tests/net.rs
        let meta = ModelMeta::live_for_tests(4, Widths { conv: [64, 64, 128, 128], fc1: 256 });
        let mut w = VocaWeights::random(meta, 3);
        assert!(w.convs_read_style());
        w.clear_conv_style();
        assert!(!w.convs_read_style());
        let model = VocaModel::from_bytes(&w.to_onnx(Precision::F32).unwrap(), "shared.onnx").unwrap();
        // more frames than a block of the network, and fewer than a window
        for frames in [1usize, 16, 300] {
            let windows = FrameWindows {
                frames: ndarray::Array2::from_shape_fn((frames, 80), |(r, c)| ((r * 80 + c) as f32 * 0.37 + frames as f32).sin()),
            };
            let a = model.network_codes_range(&windows, 0..frames).unwrap();
            // a range inside the clip gives those frames' codes of the whole clip, exactly
            if frames > 4 {
                let part = model.network_codes_range(&windows, 2..frames - 1).unwrap();
                assert_eq!(part, a.slice(ndarray::s![2..frames - 1, .., ..]), "{frames} frames: a range differs from the whole");
            }
            // the style still acts (through FC 1), and one style's codes computed alone are
            // exactly that style's among all 8
            let spread = (&a.slice(ndarray::s![.., 0, ..]) - &a.slice(ndarray::s![.., 5, ..])).iter().fold(0f32, |m, x| m.max(x.abs()));
            assert!(spread > 1e-3, "styles 0 and 5 give the same codes ({spread})");
            let all = model.codes(&windows).unwrap();
            for k in [0usize, 5, 7] {
                let one = model.codes_for_style(&windows, &StyleMix::one_hot(k).unwrap()).unwrap();
                assert_eq!(one.slice(ndarray::s![.., k, ..]), all.slice(ndarray::s![.., k, ..]), "style {k} alone and among all 8");
            }
        }
    }
}
