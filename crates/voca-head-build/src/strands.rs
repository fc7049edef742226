//! Generated textures of the detail parts: the iris's pattern and the strand images the brow
//! and lash cards are cut out by (RGBA, alpha = hair coverage). Every image is drawn by fixed
//! rules from a fixed integer hash, so the same build gives the same bytes.

use anyhow::Result;

use crate::texture::{encode_png, encode_png_rgba};

/// A number in [0, 1) from an integer (a fixed integer hash).
pub fn hash(i: u64) -> f64 {
    let mut x = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    (x >> 11) as f64 / (1u64 << 53) as f64
}

fn smoothstep(a: f64, b: f64, x: f64) -> f64 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The iris, `n`×`n` sRGB, over the iris's flat texture coordinates (the pupil's centre at the
/// middle, the iris's rim on the inscribed circle; [`crate::generate::eyeball`]): `base` (sRGB)
/// broken into radial fibres, a lighter, warmer collarette ring round the pupil with a
/// zig-zag edge, dark crypts between the fibres, a dark pupillary ruff and a dark limbal ring
/// at the rim.
pub fn iris(n: usize, base: [f32; 3], pupil_share: f64) -> Vec<[f32; 3]> {
    let tau = std::f64::consts::TAU;
    // fibre strength by angle: a sum of waves and per-bin noise
    let bins = 240usize;
    let noise: Vec<f64> = (0..bins).map(|k| hash(1000 + k as u64) * 2.0 - 1.0).collect();
    let fibre = |theta: f64, r: f64| -> f64 {
        // the fibres wave a little as they run out
        let th = theta + 0.012 * (r * 7.0 + theta * 3.0).sin();
        let x = th / tau * bins as f64;
        let k = x.floor();
        let f = x - k;
        let (a, b) = (noise[(k as i64).rem_euclid(bins as i64) as usize], noise[((k as i64) + 1).rem_euclid(bins as i64) as usize]);
        let s = f * f * (3.0 - 2.0 * f);
        let waves = 0.5 * (th * 37.0).sin() + 0.3 * (th * 71.0 + 1.3).sin() + 0.2 * (th * 113.0 + 0.4).sin();
        0.6 * (a + (b - a) * s) + 0.4 * waves
    };
    let warm = [0.46f32, 0.42, 0.28];
    let mut out = Vec::with_capacity(n * n);
    for y in 0..n {
        for x in 0..n {
            let dx = (x as f64 + 0.5) / n as f64 - 0.5;
            let dy = (y as f64 + 0.5) / n as f64 - 0.5;
            let rho = 2.0 * (dx * dx + dy * dy).sqrt();
            let theta = dy.atan2(dx);
            let r = ((rho - pupil_share) / (1.0 - pupil_share)).clamp(0.0, 1.0);
            // the collarette: a zig-zag ring a third of the way out
            let rc = 0.33 + 0.035 * (theta * 14.0).sin() + 0.015 * (theta * 31.0 + 0.7).sin();
            let inner = 1.0 - smoothstep(rc - 0.03, rc + 0.03, r);
            let ring = (-((r - rc) / 0.035).powi(2)).exp();
            let mut c: [f64; 3] = std::array::from_fn(|k| base[k] as f64 + (warm[k] - base[k]) as f64 * 0.55 * inner);
            let f = fibre(theta, r);
            let mut light = 1.0 + 0.28 * f + 0.22 * ring;
            // crypts: dark gaps where the fibres part, in the outer ciliary zone
            let crypt = smoothstep(0.55, 0.9, -f) * smoothstep(rc + 0.05, rc + 0.15, r) * (1.0 - smoothstep(0.75, 0.9, r));
            light *= 1.0 - 0.45 * crypt;
            // the dark ruff at the pupil's edge and the limbal ring at the rim
            light *= 0.45 + 0.55 * smoothstep(0.0, 0.07, r);
            light *= 1.0 - 0.7 * smoothstep(0.78, 1.0, r);
            if rho > 1.0 {
                light = 0.3;
            }
            for v in &mut c {
                *v = (*v * light).clamp(0.0, 1.0);
            }
            out.push([c[0] as f32, c[1] as f32, c[2] as f32]);
        }
    }
    out
}

/// An RGBA image being drawn on: linear coverage over a transparent background.
struct Canvas {
    w: usize,
    h: usize,
    rgba: Vec<[f64; 4]>,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Canvas {
        Canvas { w, h, rgba: vec![[0.0; 4]; w * h] }
    }

    /// A hair: a tapered stroke along the quadratic curve `a → b` bent by `bend` (pixels), of
    /// width `w0` at `a` and `w1` at `b`, colour `c`, opacity `o`, painted over what is there.
    #[expect(clippy::too_many_arguments, reason = "a stroke is these numbers")]
    fn hair(&mut self, a: [f64; 2], b: [f64; 2], bend: f64, w0: f64, w1: f64, c: [f64; 3], o: f64) {
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-9);
        let nrm = [-d[1] / len, d[0] / len];
        let mid = [(a[0] + b[0]) / 2.0 + nrm[0] * bend, (a[1] + b[1]) / 2.0 + nrm[1] * bend];
        let steps = (len * 1.5).ceil().max(2.0) as usize;
        let pts: Vec<([f64; 2], f64)> = (0..=steps)
            .map(|k| {
                let t = k as f64 / steps as f64;
                let p = std::array::from_fn(|i| (1.0 - t) * (1.0 - t) * a[i] + 2.0 * t * (1.0 - t) * mid[i] + t * t * b[i]);
                (p, w0 + (w1 - w0) * t)
            })
            .collect();
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (p, w) in &pts {
            x0 = x0.min(p[0] - w);
            y0 = y0.min(p[1] - w);
            x1 = x1.max(p[0] + w);
            y1 = y1.max(p[1] + w);
        }
        let (xa, xb) = (x0.floor().max(0.0) as usize, (x1.ceil().max(0.0) as usize).min(self.w));
        let (ya, yb) = (y0.floor().max(0.0) as usize, (y1.ceil().max(0.0) as usize).min(self.h));
        for y in ya..yb {
            for x in xa..xb {
                let q = [x as f64 + 0.5, y as f64 + 0.5];
                // coverage: the distance to the stroke's nearest segment against its half-width
                let mut cov: f64 = 0.0;
                for s in pts.windows(2) {
                    let (p, wp) = s[0];
                    let (r, wr) = s[1];
                    let e = [r[0] - p[0], r[1] - p[1]];
                    let ee = (e[0] * e[0] + e[1] * e[1]).max(1e-12);
                    let t = (((q[0] - p[0]) * e[0] + (q[1] - p[1]) * e[1]) / ee).clamp(0.0, 1.0);
                    let dist = ((q[0] - p[0] - t * e[0]).powi(2) + (q[1] - p[1] - t * e[1]).powi(2)).sqrt();
                    let half = (wp + (wr - wp) * t) / 2.0;
                    // a hair thinner than a pixel covers part of it
                    let c = if half < 0.5 {
                        (2.0 * half) * (1.0 - (dist - half).max(0.0)).clamp(0.0, 1.0)
                    } else {
                        (half + 0.5 - dist).clamp(0.0, 1.0)
                    };
                    cov = cov.max(c);
                }
                let a = cov * o;
                if a <= 0.0 {
                    continue;
                }
                let px = &mut self.rgba[y * self.w + x];
                let keep = 1.0 - a;
                for k in 0..3 {
                    px[k] = px[k] * keep + c[k] * a;
                }
                px[3] = px[3] * keep + a;
            }
        }
    }

    /// 8-bit RGBA; colour is written where there is no coverage too (the hairs' colour), so
    /// filtering at the cut-out's edge does not bleed a background in.
    fn bytes(&self, fill: [f64; 3]) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.w * self.h * 4);
        for px in &self.rgba {
            let a = px[3];
            for k in 0..3 {
                let c = if a > 1e-6 { px[k] / a } else { fill[k] };
                out.push((c.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
            out.push((a.clamp(0.0, 1.0) * 255.0).round() as u8);
        }
        out
    }
}

/// The lash strand image, `w`×`h` RGBA: the upper half holds the upper lid's lashes (roots
/// along the top edge in a dark band, tips towards the middle), the lower half the lower lid's
/// (shorter, sparser, roots along the middle). u runs along the lid.
pub fn lashes_rgba(w: usize, h: usize, colour: [f64; 3]) -> Vec<u8> {
    let mut cv = Canvas::new(w, h);
    let half = h as f64 / 2.0;
    // the upper lid's lash line: a dark band along the roots, so that the lashes read as a
    // line at a distance where single strands are too thin to show
    let band = (half * 0.1).max(1.0);
    for y in 0..band.ceil() as usize {
        let a = 1.0 - 0.4 * (y as f64 / band);
        for x in 0..w {
            let fade = smoothstep(0.0, 0.08, x as f64 / w as f64) * smoothstep(0.0, 0.08, 1.0 - x as f64 / w as f64);
            cv.rgba[y * w + x] = [colour[0] * a * fade, colour[1] * a * fade, colour[2] * a * fade, a * fade];
        }
    }
    for (row, count, reach, width, seed) in [(0.0, 70usize, 0.95, 2.6, 1u64), (half, 30, 0.3, 1.4, 2)] {
        for k in 0..count {
            let id = seed * 100_000 + k as u64;
            let u = (k as f64 + 0.5 + 0.8 * (hash(id) - 0.5)) / count as f64;
            // lashes are longest over the middle of the lid and short at its corners
            let centre = 1.0 - (2.0 * u - 1.0).powi(2);
            let len = half * reach * (0.35 + 0.65 * centre.sqrt()) * (0.8 + 0.2 * hash(id + 7));
            let x = u * w as f64;
            let drift = (u - 0.5) * w as f64 * 0.03 + (hash(id + 3) - 0.5) * 3.0;
            let shade = 0.8 + 0.4 * hash(id + 5);
            cv.hair([x, row + 0.5], [x + drift, row + 0.5 + len], (hash(id + 9) - 0.5) * 2.0, width, 0.6, colour.map(|c| c * shade), 0.95);
        }
    }
    cv.bytes(colour)
}

/// The brow strand image, `w`×`h` RGBA: u from the brow's head (left) to its tail, v from its
/// top edge to its bottom. Hairs near the head stand up; along the body they lie over towards
/// the tail; the brow is densest along its lower edge and over its body.
pub fn brows_rgba(w: usize, h: usize, colour: [f64; 3]) -> Vec<u8> {
    let mut cv = Canvas::new(w, h);
    let (wf, hf) = (w as f64, h as f64);
    let count = 420usize;
    for k in 0..count {
        let id = 50_000 + k as u64;
        let u = hash(id);
        let v = hash(id + 1);
        // fewer hairs in the tail and at the top edge
        let keep = (1.0 - 0.55 * u.powf(1.5)) * (0.55 + 0.45 * v);
        if hash(id + 2) > keep {
            continue;
        }
        // the angle from the tail's direction: about 70° at the head, 15° in the tail; the
        // hairs grow from below towards the top and the tail
        let angle = (70.0 - 55.0 * smoothstep(0.0, 0.45, u) + 12.0 * (hash(id + 3) - 0.5)).to_radians();
        let len = hf * (0.55 + 0.35 * hash(id + 4)) * (1.0 - 0.3 * u);
        let root = [u * wf, v * hf];
        let tip = [root[0] + len * angle.cos() * 1.6, root[1] - len * angle.sin()];
        let shade = 0.75 + 0.5 * hash(id + 5);
        cv.hair(root, tip, (hash(id + 6) - 0.5) * 1.5 + 0.7, 2.2, 0.7, colour.map(|c| c * shade), 0.9);
    }
    cv.bytes(colour)
}

/// The iris as PNG.
pub fn iris_png(n: usize, base: [f32; 3], pupil_share: f64) -> Result<Vec<u8>> {
    let rgb: Vec<u8> =
        iris(n, base, pupil_share).into_iter().flat_map(|c| c.map(|x| (x * 255.0).round().clamp(0.0, 255.0) as u8)).collect();
    encode_png(n, n, &rgb)
}

/// The lash strands as PNG.
pub fn lashes_png(w: usize, h: usize, colour: [f64; 3]) -> Result<Vec<u8>> {
    encode_png_rgba(w, h, &lashes_rgba(w, h, colour))
}

/// The brow strands as PNG.
pub fn brows_png(w: usize, h: usize, colour: [f64; 3]) -> Result<Vec<u8>> {
    encode_png_rgba(w, h, &brows_rgba(w, h, colour))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_iris_has_fibres_and_a_dark_rim() {
        let n = 128;
        let img = iris(n, [0.30, 0.45, 0.64], 0.34);
        let lum = |x: usize, y: usize| img[y * n + x].iter().sum::<f32>() / 3.0;
        // round a circle in the middle of the iris band, brightness varies (fibres)
        let ring: Vec<f32> = (0..360)
            .map(|d| {
                let a = (d as f64).to_radians();
                let r = 0.5 * 0.75 * n as f64 / 1.0;
                lum((n as f64 / 2.0 + r * a.cos()) as usize, (n as f64 / 2.0 + r * a.sin()) as usize)
            })
            .collect();
        let mean = ring.iter().sum::<f32>() / ring.len() as f32;
        let var = ring.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / ring.len() as f32;
        assert!(var.sqrt() > 0.05 * mean, "fibres: sd {} of mean {mean}", var.sqrt());
        let rim = lum(n / 2 + (0.49 * n as f64) as usize, n / 2);
        assert!(rim < 0.6 * mean, "a dark limbal ring: {rim} vs {mean}");
    }

    #[test]
    fn strand_images_are_cut_outs_with_hairs() {
        for img in [lashes_rgba(256, 64, [0.05; 3]), brows_rgba(256, 64, [0.15; 3])] {
            let alpha: Vec<u8> = img.chunks(4).map(|p| p[3]).collect();
            let opaque = alpha.iter().filter(|&&a| a > 128).count() as f64 / alpha.len() as f64;
            assert!(opaque > 0.08 && opaque < 0.85, "part hair, part gap: {opaque}");
        }
    }
}
