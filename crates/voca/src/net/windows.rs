//! Feature windows as in VOCA: features linearly resampled to 60 fps, then a window of
//! W = 16 frames around each output frame, zero padded at both ends.

use ndarray::{Array2, Array3, s};

use crate::features::Features;
use crate::{FPS, WINDOW};

/// Number of 60 fps frames for `duration` seconds: `round(60 · T)`, at least one.
pub fn frame_count(duration: f32) -> usize {
    ((FPS * duration).round() as usize).max(1)
}

/// Linearly resamples `[frames, dim]` features from `fps_in` to `fps_out`, producing
/// `frames_out` frames; output frame `j` samples time `j / fps_out` (clamped to the ends).
pub fn resample_features(data: &Array2<f32>, fps_in: f32, fps_out: f32, frames_out: usize) -> Array2<f32> {
    let (n, d) = data.dim();
    let mut out = Array2::zeros((frames_out, d));
    if n == 0 {
        return out;
    }
    for j in 0..frames_out {
        let (i0, i1, t) = resample_position(j, fps_in, fps_out, n);
        let mut row = out.row_mut(j);
        row.assign(&data.row(i0));
        if t > 0.0 {
            row *= 1.0 - t;
            row.scaled_add(t, &data.row(i1));
        }
    }
    out
}

/// Rows of a window after its own frame when the window is centred (VOCA's): window `j` holds
/// frames `j − 8 ..= j + 7`. A model trained for live speech reads fewer rows ahead
/// ([`crate::net::ModelMeta::window_ahead`]).
pub const CENTRED_AHEAD: usize = WINDOW / 2 - 1;

/// The first frame window `j` reads when it reads `ahead` frames after `j` (the window is
/// `W` frames long): `j + ahead + 1 − W`, possibly before the clip.
pub fn window_start(j: usize, ahead: usize) -> isize {
    j as isize + ahead as isize + 1 - WINDOW as isize
}

/// Where output frame `j` of [`resample_features`] reads `n ≥ 1` input frames: rows `i0` and
/// `i1` mixed as `(1 − t) · i0 + t · i1`.
pub fn resample_position(j: usize, fps_in: f32, fps_out: f32, n: usize) -> (usize, usize, f32) {
    let x = (j as f32 / fps_out * fps_in).clamp(0.0, (n - 1) as f32);
    let i0 = x.floor() as usize;
    (i0, (i0 + 1).min(n - 1), x - i0 as f32)
}

/// Windows `[frames, W, dim]` of 60 fps features; window `j` holds frames `j − W/2 .. j + W/2`
/// (or, through [`FrameWindows::window_into_ahead`], any `W` frames ending `ahead` after `j`).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameWindows {
    /// The resampled 60 fps features `[frames, dim]`.
    pub frames: Array2<f32>,
}

impl FrameWindows {
    /// The feature rows `j + o` for each offset `o`, side by side (a row before the clip is its
    /// first, one after it its last; empty for a clip without rows).
    pub fn rows_around(&self, j: usize, offsets: &[i32]) -> Vec<f32> {
        let mut v = Vec::with_capacity(offsets.len() * self.frames.ncols());
        self.rows_around_into(j, offsets, &mut v);
        v
    }

    /// [`FrameWindows::rows_around`] appended to `out`.
    pub fn rows_around_into(&self, j: usize, offsets: &[i32], out: &mut Vec<f32>) {
        let Some(last) = self.frames.nrows().checked_sub(1) else { return };
        for &o in offsets {
            let row = (j as i64 + i64::from(o)).clamp(0, last as i64) as usize;
            match self.frames.row(row).as_slice() {
                Some(r) => out.extend_from_slice(r),
                None => out.extend(self.frames.row(row).iter().copied()),
            }
        }
    }

    /// Resamples encoder features to 60 fps over the clip's duration.
    pub fn from_features(features: &Features) -> Self {
        let n = frame_count(features.duration);
        FrameWindows { frames: resample_features(&features.data, features.fps, FPS, n) }
    }

    /// Number of output frames.
    pub fn len(&self) -> usize {
        self.frames.nrows()
    }

    /// Whether there are no frames.
    pub fn is_empty(&self) -> bool {
        self.frames.nrows() == 0
    }

    /// Feature dimension.
    pub fn dim(&self) -> usize {
        self.frames.ncols()
    }

    /// Writes window `j` (`[W, dim]`) into `out`, zero padded outside the clip.
    pub fn window_into(&self, j: usize, out: ndarray::ArrayViewMut2<f32>) {
        self.window_into_ahead(j, CENTRED_AHEAD, out);
    }

    /// Writes the window of frame `j` that ends `ahead` frames after it (`[W, dim]`, frames
    /// `j + ahead + 1 − W ..= j + ahead`) into `out`, zero padded outside the clip.
    pub fn window_into_ahead(&self, j: usize, ahead: usize, mut out: ndarray::ArrayViewMut2<f32>) {
        let n = self.len() as isize;
        let start = window_start(j, ahead);
        for w in 0..WINDOW {
            let i = start + w as isize;
            if i >= 0 && i < n {
                out.row_mut(w).assign(&self.frames.row(i as usize));
            } else {
                out.row_mut(w).fill(0.0);
            }
        }
    }

    /// All windows `[frames, W, dim]`.
    pub fn windows(&self) -> Array3<f32> {
        self.windows_ahead(CENTRED_AHEAD)
    }

    /// All windows `[frames, W, dim]`, each ending `ahead` frames after its frame.
    pub fn windows_ahead(&self, ahead: usize) -> Array3<f32> {
        let mut out = Array3::zeros((self.len(), WINDOW, self.dim()));
        for j in 0..self.len() {
            self.window_into_ahead(j, ahead, out.slice_mut(s![j, .., ..]));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resample_keeps_a_ramp_linear() {
        let data = Array2::from_shape_fn((50, 2), |(i, c)| i as f32 + c as f32 * 100.0);
        let r = resample_features(&data, 50.0, 60.0, 60);
        for j in 0..59 {
            let t = j as f32 / 60.0 * 50.0;
            assert!((r[[j, 0]] - t.min(49.0)).abs() < 1e-4);
            assert!((r[[j, 1]] - 100.0 - t.min(49.0)).abs() < 1e-4);
        }
    }

    #[test]
    fn windows_are_centred_and_zero_padded() {
        let f = Features { data: Array2::from_shape_fn((50, 1), |(i, _)| i as f32 + 1.0), fps: 60.0, duration: 50.0 / 60.0 };
        let w = FrameWindows::from_features(&f);
        assert_eq!(w.len(), 50);
        let all = w.windows();
        // window 0: 8 zero frames then frames 0..8
        assert!(all.slice(s![0, ..8, 0]).iter().all(|&x| x == 0.0));
        assert_eq!(all[[0, 8, 0]], 1.0);
        // window 20 holds frames 12..28
        assert_eq!(all[[20, 0, 0]], 13.0);
        assert_eq!(all[[20, 15, 0]], 28.0);
        // last window is padded at its end
        assert_eq!(all[[49, 8, 0]], 50.0);
        assert!(all.slice(s![49, 9.., 0]).iter().all(|&x| x == 0.0));
    }
}
