//! The skin's colour texture, baked from MakeHuman's region masks.
//!
//! The wheel's `mpfb2/textures/mpfb_*.jpg` are greyscale masks over the body's texture layout
//! (2048²): where the face, lips, ears, eyelids and the inside of the mouth are. MakeHuman's
//! procedural skin (`mpfb2/node_trees/enhanced_skin.json`, `settings/enhanced_settings.default.json`)
//! gives every region the same base and a 5 % red mix-in; it has no colour map. The bake keeps
//! that recipe and gives the regions the colours a skin shader would: a warmer, redder face
//! centre, pink ears and lids, rose lips and a dark red inside of the mouth. The result is an
//! sRGB PNG over the head's texture coordinates (glTF convention, origin top left), the same
//! bytes for the same masks.

use std::path::Path;

use anyhow::{Context, Result, bail};

/// The masks the bake reads, under `anny/data/mpfb2/textures/`.
pub const MASKS: [&str; 5] = ["mpfb_face.jpg", "mpfb_lips.jpg", "mpfb_ears.jpg", "mpfb_eyelids.jpg", "mpfb_inside-mouth.jpg"];

/// Where the masks are in the unzipped wheel.
pub const MASK_DIR: &str = "anny/data/mpfb2/textures";

/// The skin's base colour, sRGB.
pub const SKIN_SRGB: [f32; 3] = [0.87, 0.68, 0.57];

/// A greyscale mask, values 0–1.
#[derive(Clone, Debug)]
pub struct Mask {
    /// Width and height in pixels.
    pub size: (usize, usize),
    /// Row-major values.
    pub data: Vec<f32>,
}

impl Mask {
    /// Decodes a greyscale JPEG mask.
    pub fn load(path: &Path) -> Result<Mask> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let opts = zune_core::options::DecoderOptions::default().jpeg_set_out_colorspace(zune_core::colorspace::ColorSpace::Luma);
        let mut dec = zune_jpeg::JpegDecoder::new_with_options(std::io::Cursor::new(&bytes), opts);
        let pixels = dec.decode().map_err(|e| anyhow::anyhow!("{}: {e:?}", path.display()))?;
        let info = dec.info().context("no image header")?;
        let size = (info.width as usize, info.height as usize);
        if pixels.len() != size.0 * size.1 {
            bail!("{}: {} values for a {}×{} greyscale image", path.display(), pixels.len(), size.0, size.1);
        }
        Ok(Mask { size, data: pixels.into_iter().map(|p| p as f32 / 255.0).collect() })
    }

    /// The mean over the block of pixels that output texel `(x, y)` of an `n`×`n` texture covers.
    fn texel(&self, x: usize, y: usize, n: usize) -> f32 {
        let (w, h) = self.size;
        let (x0, x1) = (x * w / n, ((x + 1) * w / n).max(x * w / n + 1));
        let (y0, y1) = (y * h / n, ((y + 1) * h / n).max(y * h / n + 1));
        let mut s = 0.0;
        for yy in y0..y1 {
            for xx in x0..x1 {
                s += self.data[yy * w + xx];
            }
        }
        s / ((x1 - x0) * (y1 - y0)) as f32
    }
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    let t = t.clamp(0.0, 1.0);
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

/// The skin colour (sRGB) given the masks' values at a texel: `[face, lips, ears, eyelids,
/// inside mouth]`.
pub fn skin_colour(m: [f32; 5]) -> [f32; 3] {
    let [face, lips, ears, lids, inside] = m;
    // MakeHuman's 5 % red mix-in everywhere
    let mut c = mix(SKIN_SRGB, [1.0, 0.2, 0.2], 0.05);
    // the face centre (nose, cheeks) a little warmer
    c = mix(c, [0.88, 0.60, 0.53], 0.35 * face * face);
    c = mix(c, [0.85, 0.58, 0.52], 0.45 * ears);
    c = mix(c, [0.76, 0.55, 0.50], 0.45 * lids);
    c = mix(c, [0.72, 0.42, 0.41], 0.9 * lips);
    mix(c, [0.42, 0.16, 0.16], inside)
}

/// The colour of the crease where the lips meet, sRGB: a darker, redder lip.
pub const CREASE_SRGB: [f32; 3] = [0.40, 0.17, 0.17];

/// How strongly the crease darkens the lips where its weight is one.
pub const CREASE_STRENGTH: f32 = 0.85;

/// A triangle in texture space (glTF convention, 0–1) with a weight at each corner.
pub type WeightedTriangle = ([[f32; 2]; 3], [f32; 3]);

/// The largest corner-interpolated weight of `triangles` at each texel of an `n`×`n` image.
pub fn rasterize(triangles: &[WeightedTriangle], n: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; n * n];
    for (uv, w) in triangles {
        let p = uv.map(|t| [t[0] as f64 * n as f64, t[1] as f64 * n as f64]);
        let (x0, x1) = (p.iter().map(|q| q[0]).fold(f64::MAX, f64::min), p.iter().map(|q| q[0]).fold(f64::MIN, f64::max));
        let (y0, y1) = (p.iter().map(|q| q[1]).fold(f64::MAX, f64::min), p.iter().map(|q| q[1]).fold(f64::MIN, f64::max));
        let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        if area.abs() < 1e-12 {
            continue;
        }
        // texels whose centre is inside, and those the edges cross (one texel's slack)
        for y in (y0.floor().max(0.0) as usize)..(y1.ceil().max(0.0) as usize).min(n) {
            for x in (x0.floor().max(0.0) as usize)..(x1.ceil().max(0.0) as usize).min(n) {
                let q = [x as f64 + 0.5, y as f64 + 0.5];
                let edge = |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]) * (q[1] - a[1]) - (q[0] - a[0]) * (b[1] - a[1])) / area;
                let b = [edge(p[1], p[2]), edge(p[2], p[0]), edge(p[0], p[1])];
                let slack = 1.0 / (area.abs().sqrt() + 1.0);
                if b.iter().all(|&t| t >= -slack) {
                    let v = (b[0].max(0.0) * w[0] as f64 + b[1].max(0.0) * w[1] as f64 + b[2].max(0.0) * w[2] as f64)
                        / (b[0].max(0.0) + b[1].max(0.0) + b[2].max(0.0)).max(1e-12);
                    let o = &mut out[y * n + x];
                    *o = o.max(v as f32);
                }
            }
        }
    }
    out
}

/// Bakes the `n`×`n` sRGB skin texture from the masks in `dir` and encodes it as PNG; `crease`
/// (texture-space triangles weighted 0–1 at their corners) darkens the lips where they meet,
/// so that a closed mouth shows its seam.
pub fn bake_skin(dir: &Path, n: usize, crease: &[WeightedTriangle]) -> Result<Vec<u8>> {
    let masks: Vec<Mask> = MASKS.iter().map(|f| Mask::load(&dir.join(f))).collect::<Result<_>>()?;
    let seam = rasterize(crease, n);
    let mut rgb = Vec::with_capacity(n * n * 3);
    for y in 0..n {
        for x in 0..n {
            let v: [f32; 5] = std::array::from_fn(|k| masks[k].texel(x, y, n));
            let c = mix(skin_colour(v), CREASE_SRGB, CREASE_STRENGTH * seam[y * n + x]);
            for c in c {
                rgb.push((c * 255.0).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    encode_png(n, n, &rgb)
}

/// Encodes 8-bit RGB pixels as PNG with fixed settings (the same pixels, the same bytes).
pub fn encode_png(width: usize, height: usize, rgb: &[u8]) -> Result<Vec<u8>> {
    encode(width, height, rgb, png::ColorType::Rgb)
}

/// Encodes 8-bit RGBA pixels as PNG with fixed settings.
pub fn encode_png_rgba(width: usize, height: usize, rgba: &[u8]) -> Result<Vec<u8>> {
    encode(width, height, rgba, png::ColorType::Rgba)
}

fn encode(width: usize, height: usize, px: &[u8], color: png::ColorType) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::High);
        enc.set_filter(png::Filter::Paeth);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut w = enc.write_header().context("PNG header")?;
        w.write_image_data(px).context("PNG data")?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_get_their_colours() {
        let skin = skin_colour([0.0; 5]);
        let lips = skin_colour([0.0, 1.0, 0.0, 0.0, 0.0]);
        let inside = skin_colour([0.0, 0.0, 0.0, 0.0, 1.0]);
        assert!(skin.iter().all(|&c| c > 0.5), "skin is light, not black: {skin:?}");
        assert!(lips[0] / lips[1] > skin[0] / skin[1] * 1.2, "lips are redder: {lips:?} vs {skin:?}");
        assert!(inside.iter().sum::<f32>() < 0.5 * skin.iter().sum::<f32>(), "the inside of the mouth is dark");
    }

    #[test]
    fn masks_average_down_and_the_png_is_deterministic() {
        let m = Mask { size: (4, 4), data: (0..16).map(|i| if i % 4 < 2 { 1.0 } else { 0.0 }).collect() };
        assert_eq!(m.texel(0, 0, 2), 1.0);
        assert_eq!(m.texel(1, 1, 2), 0.0);
        let px: Vec<u8> = (0..2 * 2 * 3).map(|i| (i * 20) as u8).collect();
        let a = encode_png(2, 2, &px).unwrap();
        assert_eq!(a, encode_png(2, 2, &px).unwrap());
        assert!(a.starts_with(b"\x89PNG\r\n\x1a\n"));
    }

    #[test]
    fn weighted_triangles_rasterize_with_their_corner_weights() {
        let t: WeightedTriangle = ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [1.0, 0.0, 0.0]);
        let img = rasterize(&[t], 16);
        assert!(img[0] > 0.85, "near the weighted corner: {}", img[0]);
        assert!(img[15 * 16 + 15] == 0.0, "outside the triangle");
        assert!(img[8] < 0.55 && img[8] > 0.3, "halfway along an edge: {}", img[8]);
    }
}
