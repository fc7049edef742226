//! Streaming a live model: a model whose features are a frame-local filterbank
//! ([`LogMel::LIVE`]) and whose windows read only a few rows ahead
//! ([`crate::net::ModelMeta::window_ahead`]).
//!
//! Every stage is computed once, as soon as its inputs are final: a 100 fps log-mel frame once
//! its 25 ms of audio are in, a 60 fps row once both frames it interpolates are, and a frame's
//! code once the rows of its window are. A push costs work in proportion to the audio it brings,
//! and each stage runs the same arithmetic as the whole clip (`Pipeline`), so a finished 16 kHz
//! stream has the whole clip's codes (other rates are resampled in short overlapping blocks:
//! equal to a few parts in 10⁴).

use ndarray::{Array2, Array3};

use crate::audio::{resample, resampled_len};
use crate::features::{LogMel, LogMelConfig, MelScratch, reflect_index};
use crate::net::{FrameWindows, ModelError, VocaModel, frame_count, resample_position};
use crate::{FPS, SAMPLE_RATE, WINDOW};

/// Input samples of overlap on each side of a resampled block, so that the samples kept lie
/// beyond the reach of the resampler's filter at the block's edges.
const RESAMPLE_MARGIN_S: f64 = 0.012;

/// Whether `model` streams incrementally ([`Live`]).
pub fn is_live(model: &VocaModel) -> bool {
    model.meta().encoder == LogMel::LIVE
}

/// The look-ahead of a live model, seconds: the rows its window reads after a frame, the
/// interpolation to 60 fps and half the filterbank's window.
pub fn lookahead_s(model: &VocaModel) -> f32 {
    let c = LogMelConfig::live();
    let rows = model.meta().window_ahead as f32 / FPS;
    let interp = c.hop as f32 / SAMPLE_RATE as f32;
    let half = (c.n_fft / 2) as f32 / SAMPLE_RATE as f32;
    rows + interp + half
}

/// The incremental state of one live stream.
#[derive(Clone)]
pub struct Live {
    mel: std::sync::Arc<LogMel>,
    /// FFT buffers and one row of band energies, reused from push to push.
    scratch: MelScratch,
    row: Vec<f32>,
    ahead: usize,
    rate: u32,
    /// Input samples not yet resampled, from input index `in_start` (non-16 kHz input).
    input: Vec<f32>,
    in_start: usize,
    received: usize,
    /// The first `n_fft` samples at 16 kHz (the start's reflection reads them).
    head: Vec<f32>,
    /// 16 kHz samples from `tail_start` on.
    tail: Vec<f32>,
    tail_start: usize,
    n16: usize,
    /// Log-mel rows (100 fps), flat, from row `mel_start`; `mel_done` rows are final.
    mel_rows: Vec<f32>,
    mel_start: usize,
    mel_done: usize,
    /// 60 fps rows, flat, from row `r60_start`; `r60_done` are final.
    rows: Vec<f32>,
    r60_start: usize,
    r60_done: usize,
    emitted: usize,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live").field("received", &self.received).field("emitted", &self.emitted).finish()
    }
}

impl Live {
    /// A stream of `model` (a live one) for input at `rate` Hz.
    pub fn new(model: &VocaModel, rate: u32) -> Self {
        let mel = LogMel::new(LogMelConfig::live());
        Live {
            scratch: mel.scratch(),
            row: vec![0.0; mel.config().n_mels],
            mel: std::sync::Arc::new(mel),
            ahead: model.meta().window_ahead,
            rate,
            input: Vec::new(),
            in_start: 0,
            received: 0,
            head: Vec::new(),
            tail: Vec::new(),
            tail_start: 0,
            n16: 0,
            mel_rows: Vec::new(),
            mel_start: 0,
            mel_done: 0,
            rows: Vec::new(),
            r60_start: 0,
            r60_done: 0,
            emitted: 0,
        }
    }

    /// Frames handed out.
    pub fn emitted(&self) -> usize {
        self.emitted
    }

    fn dim(&self) -> usize {
        self.mel.config().n_mels
    }

    /// Adds input samples; returns the codes of the frames that became final.
    pub fn push(&mut self, model: &VocaModel, samples: &[f32]) -> Result<Array3<f32>, ModelError> {
        self.received += samples.len();
        if self.rate == SAMPLE_RATE {
            self.add_16k(samples);
        } else {
            self.input.extend_from_slice(samples);
            self.resample_ready(false);
        }
        self.advance(model, false)
    }

    /// Ends the stream: the codes of the remaining frames, up to the whole clip's count.
    pub fn finish(&mut self, model: &VocaModel) -> Result<Array3<f32>, ModelError> {
        if self.rate != SAMPLE_RATE {
            self.resample_ready(true);
        }
        if self.n16 == 0 {
            return Ok(Array3::zeros((0, crate::NUM_STYLES, crate::CODE_DIM)));
        }
        self.advance(model, true)
    }

    fn add_16k(&mut self, samples: &[f32]) {
        let n_fft = self.mel.config().n_fft;
        if self.head.len() < n_fft {
            let take = (n_fft - self.head.len()).min(samples.len());
            self.head.extend_from_slice(&samples[..take]);
        }
        self.tail.extend_from_slice(samples);
        self.n16 += samples.len();
    }

    /// Resamples the input to 16 kHz in blocks that start on the 0.1 s grid a margin before
    /// the first sample wanted, keeping the outputs a margin away from the block's end (all of
    /// them at the end of the stream, up to the whole clip's resampled length).
    fn resample_ready(&mut self, end: bool) {
        let (rate, sr) = (u64::from(self.rate), u64::from(SAMPLE_RATE));
        let in_end = self.in_start + self.input.len();
        let margin_in = (RESAMPLE_MARGIN_S * rate as f64).ceil() as usize;
        let reach16 = if end {
            resampled_len(self.received, self.rate, SAMPLE_RATE)
        } else {
            (in_end.saturating_sub(margin_in) as u64 * sr / rate) as usize
        };
        if reach16 <= self.n16 || self.input.is_empty() {
            return;
        }
        let grid_in = self.rate as usize / 10;
        let want_in = (self.n16 as u64 * rate / sr) as usize;
        let start_in = (want_in.saturating_sub(margin_in) / grid_in * grid_in).max(self.in_start);
        let out = resample(&self.input[start_in - self.in_start..], self.rate, SAMPLE_RATE);
        let start16 = (start_in as u64 * sr / rate) as usize;
        let from = self.n16 - start16;
        let mut fresh: Vec<f32> = out.get(from..(reach16 - start16).min(out.len())).unwrap_or_default().to_vec();
        if end {
            // the block's own rounding may leave the last sample out
            let last = fresh.last().copied().or(self.tail.last().copied()).unwrap_or(0.0);
            fresh.resize(reach16 - self.n16, last);
        }
        self.add_16k(&fresh);
        // keep the input the next block reads (it starts on the grid, a margin back)
        let keep_in = ((self.n16 as u64 * rate / sr) as usize).saturating_sub(margin_in + grid_in) / grid_in * grid_in;
        if keep_in > self.in_start {
            self.input.drain(..keep_in - self.in_start);
            self.in_start = keep_in;
        }
    }

    /// Computes every final log-mel frame, 60 fps row and code; at the end, the rest.
    fn advance(&mut self, model: &VocaModel, end: bool) -> Result<Array3<f32>, ModelError> {
        let c = self.mel.config().clone(); // a few numbers; frees `self` for the loop
        let d = self.dim();
        let half = c.n_fft / 2;
        let n = self.n16;
        // 100 fps frames: final once all their samples are in (no reflection at the end)
        let mel_total = match (end, n > half) {
            (true, _) => self.mel.frame_count(n),
            (false, true) => (n - half - 1) / c.hop + 1,
            (false, false) => 0,
        };
        while self.mel_done < mel_total {
            let t = self.mel_done;
            let (head, tail, tail_start) = (&self.head, &self.tail, self.tail_start);
            let at = |i: usize| if i < head.len() { head[i] } else { tail[i - tail_start] };
            let get = |i: isize| -> f32 {
                if end {
                    reflect_index(i, n).map_or(0.0, at)
                } else {
                    // before the end only the start reflects (`i < 0`); every frame is in
                    at(i.unsigned_abs())
                }
            };
            self.mel.frame_energies(t, get, &mut self.scratch, &mut self.row);
            LogMel::log_floor(&mut self.row);
            self.mel_rows.extend_from_slice(&self.row);
            self.mel_done += 1;
        }
        // 60 fps rows
        let fps_in = SAMPLE_RATE as f32 / c.hop as f32;
        let r60_total = if end {
            frame_count((n as f64 / f64::from(SAMPLE_RATE)) as f32)
        } else {
            // rows whose two frames are final
            let mut j = self.r60_done;
            while resample_position(j, fps_in, FPS, usize::MAX).1 < self.mel_done {
                j += 1;
            }
            j
        };
        let n_mel = if end { self.mel_done.max(1) } else { usize::MAX };
        if self.mel_done == 0 {
            return Ok(Array3::zeros((0, crate::NUM_STYLES, crate::CODE_DIM)));
        }
        while self.r60_done < r60_total {
            let (i0, i1, t) = resample_position(self.r60_done, fps_in, FPS, n_mel);
            for k in 0..d {
                let a = self.mel_rows[(i0 - self.mel_start) * d + k];
                let mut v = a;
                if t > 0.0 {
                    let b = self.mel_rows[(i1 - self.mel_start) * d + k];
                    v = a * (1.0 - t);
                    v += t * b;
                }
                self.rows.push(v);
            }
            self.r60_done += 1;
        }
        // codes of the frames whose windows are final
        let ready = if end { self.r60_done } else { self.r60_done.saturating_sub(self.ahead) };
        let codes = if ready > self.emitted {
            self.codes(model, self.emitted..ready, end)?
        } else {
            Array3::zeros((0, crate::NUM_STYLES, crate::CODE_DIM))
        };
        self.emitted = self.emitted.max(ready);
        self.forget();
        Ok(codes)
    }

    fn codes(&self, model: &VocaModel, frames: std::ops::Range<usize>, end: bool) -> Result<Array3<f32>, ModelError> {
        let d = self.dim();
        let back = WINDOW - 1 - self.ahead;
        let lo = frames.start.saturating_sub(back).max(self.r60_start);
        let hi = if end { self.r60_done } else { (frames.end + self.ahead).min(self.r60_done) };
        let local = Array2::from_shape_vec((hi - lo, d), self.rows[(lo - self.r60_start) * d..(hi - self.r60_start) * d].to_vec())
            .expect("rows × D");
        let windows = FrameWindows { frames: local };
        model.codes_range(&windows, frames.start - lo..frames.end - lo)
    }

    /// Drops what no later frame reads.
    fn forget(&mut self) {
        let d = self.dim();
        let c = self.mel.config();
        // 60 fps rows before the next frame's window
        let keep60 = self.emitted.saturating_sub(WINDOW).max(self.r60_start);
        if keep60 > self.r60_start + 256 {
            self.rows.drain(..(keep60 - self.r60_start) * d);
            self.r60_start = keep60;
        }
        // log-mel rows before the next 60 fps row's first
        let keep_mel = resample_position(self.r60_done, SAMPLE_RATE as f32 / c.hop as f32, FPS, usize::MAX).0.saturating_sub(2);
        let keep_mel = keep_mel.min(self.mel_done).max(self.mel_start);
        if keep_mel > self.mel_start + 256 {
            self.mel_rows.drain(..(keep_mel - self.mel_start) * d);
            self.mel_start = keep_mel;
        }
        // samples before the next frame's window, less a hop, kept for the end's reflection
        let keep16 = (self.mel_done * c.hop).saturating_sub(c.n_fft + c.hop).max(self.tail_start);
        if keep16 > self.tail_start + 16_000 {
            self.tail.drain(..keep16 - self.tail_start);
            self.tail_start = keep16;
        }
    }
}

#[cfg(test)]
mod tests {
    use ndarray::s;

    use super::*;

    #[test]
    fn a_live_stream_has_the_whole_clips_log_mel_rows() {
        // the incremental filterbank against the whole clip's, chunk sizes that cut frames
        let samples: Vec<f32> = (0..16_000 * 2 + 77).map(|i| ((i as f32) * 0.013).sin() * (1.0 + (i % 97) as f32 * 0.01)).collect();
        let mel = LogMel::new(LogMelConfig::live());
        let mut whole = mel.mel_energies(&samples);
        LogMel::log_floor(whole.as_slice_mut().unwrap());
        let weights = crate::net::VocaWeights::random(crate::net::ModelMeta::live_for_tests(4, crate::net::VOCA_WIDTHS), 3);
        let model = VocaModel::from_bytes(&weights.to_onnx(crate::net::onnx::Precision::F32).unwrap(), "t.onnx").unwrap();
        let mut live = Live::new(&model, SAMPLE_RATE);
        for piece in samples.chunks(333) {
            live.push(&model, piece).unwrap();
        }
        live.finish(&model).unwrap();
        assert_eq!(live.mel_done, whole.nrows());
        let got = Array2::from_shape_vec((live.mel_done - live.mel_start, 80), live.mel_rows.clone()).unwrap();
        let want = whole.slice(s![live.mel_start.., ..]);
        let worst = got.iter().zip(want.iter()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "log-mel rows differ by {worst}");
    }
}
