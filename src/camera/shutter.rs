//! The camera in time: when each row of a frame is exposed, and how a frame that integrates
//! over its exposure is made of sub-frames rendered at instants.
//!
//! A frame is read out at the control step's time `t_end`: its last row's exposure ends then.
//! Row r (0 at the top) starts its exposure `r · readout / H` after row 0 (a rolling shutter's
//! line time is readout / H; a global shutter's rows all start together) and is exposed for
//! `exposure` seconds. A pixel's value is the mean of the scene's light over its row's
//! exposure, and the time it refers to is the middle of that exposure. Pure math, no I/O.

use serde::{Deserialize, Serialize};

/// How the rows of a frame are exposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shutter {
    /// Every row over the same interval.
    #[default]
    Global,
    /// Row r starts r · readout / H after the first.
    Rolling,
}

impl Shutter {
    pub fn as_str(&self) -> &'static str {
        match self {
            Shutter::Global => "global",
            Shutter::Rolling => "rolling",
        }
    }
}

/// When a camera's rows are exposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Each row's exposure, s (0: an instant).
    pub exposure: f64,
    /// The time from the first row's exposure start to the last one's plus one line time, s
    /// (0 for a global shutter, whatever the sensor's readout).
    pub readout: f64,
    /// Rows in the image.
    pub height: u32,
}

impl Timing {
    /// The timing of a camera of `height` rows with this shutter, exposure and readout (the
    /// readout counts only for a rolling shutter).
    pub fn new(shutter: Shutter, exposure: f64, readout: f64, height: u32) -> Timing {
        let readout = if shutter == Shutter::Rolling { readout } else { 0.0 };
        Timing { exposure, readout, height }
    }

    /// Whether every pixel is seen at one instant, the frame's end (no exposure time, no row
    /// skew): the frame is one render.
    pub fn is_instant(&self) -> bool {
        !(self.exposure > 0.0 || self.readout > 0.0)
    }

    /// The time between row starts, s.
    pub fn line_time(&self) -> f64 {
        self.readout / self.height.max(1) as f64
    }

    /// When row 0's exposure starts, for a frame read out at `t_end`.
    pub fn start(&self, t_end: f64) -> f64 {
        t_end - self.exposure - self.line_time() * (self.height.max(1) - 1) as f64
    }

    /// Row `row`'s exposure (start, end) for a frame read out at `t_end`; `row` may be
    /// fractional (a point between rows) and is clamped to the image.
    pub fn row(&self, row: f64, t_end: f64) -> (f64, f64) {
        let r = row.clamp(0.0, (self.height.max(1) - 1) as f64);
        let s = self.start(t_end) + r * self.line_time();
        (s, s + self.exposure)
    }

    /// The middle of row `row`'s exposure: the time a point seen on that row refers to.
    pub fn seen_at(&self, row: f64, t_end: f64) -> f64 {
        let (s, e) = self.row(row, t_end);
        0.5 * (s + e)
    }

    /// The span that some row is exposed in: (first row's start, `t_end`).
    pub fn span(&self, t_end: f64) -> (f64, f64) {
        (self.start(t_end), t_end)
    }

    /// The sub-frames that make a frame read out at `t_end`, for an image in which nothing
    /// moves faster than `speed_px_s`: a global frame is split so that nothing moves more than
    /// `step_px` (0.5 px by default) between two sub-frames, a rolling one so that nothing moves
    /// more than half of it within the rows that share a sub-frame; at most `max` of them (and
    /// `cut` says when the bound decided).
    pub fn subframes(&self, t_end: f64, speed_px_s: f64, step_px: f64, max: usize) -> SubFrames {
        let (a, b) = self.span(t_end);
        let (step_px, length) = if self.readout > 0.0 { (0.5 * step_px, b - a) } else { (step_px, self.exposure) };
        let wanted = (speed_px_s.max(0.0) * length / step_px).ceil();
        let wanted = if wanted.is_finite() { wanted.max(1.0) } else { f64::INFINITY };
        let max = max.max(1);
        let n = if wanted > max as f64 { max } else { wanted as usize };
        let width = (b - a) / n as f64;
        let intervals =
            (0..n).map(|j| (a + j as f64 * width, if j + 1 == n { b } else { a + (j + 1) as f64 * width })).collect();
        SubFrames { timing: *self, t_end, intervals, cut: wanted > max as f64 }
    }
}

/// A frame as sub-frames: sub-frame j is rendered at the middle of its interval and stands for
/// the scene over that interval.
#[derive(Debug, Clone, PartialEq)]
pub struct SubFrames {
    timing: Timing,
    t_end: f64,
    /// Each sub-frame's interval (start, end), in time order, covering the frame's span.
    pub intervals: Vec<(f64, f64)>,
    /// Whether the bound on their number, not the image motion, set the number.
    pub cut: bool,
}

impl SubFrames {
    /// How many.
    pub fn len(&self) -> usize {
        self.intervals.len()
    }

    pub fn is_empty(&self) -> bool {
        self.intervals.is_empty()
    }

    /// The instant sub-frame `j` is rendered at.
    pub fn time(&self, j: usize) -> f64 {
        let (a, b) = self.intervals[j];
        0.5 * (a + b)
    }

    /// The weight of sub-frame `j` in row `row`: the part of the row's exposure that the
    /// sub-frame's interval covers (for an instant row, 1 for the sub-frame whose interval holds
    /// the instant). A row's weights sum to 1.
    pub fn weight(&self, j: usize, row: u32) -> f64 {
        let (lo, hi) = self.intervals[j];
        let (s, e) = self.timing.row(row as f64, self.t_end);
        if self.timing.exposure > 0.0 {
            ((hi.min(e) - lo.max(s)).max(0.0)) / self.timing.exposure
        } else {
            // An instant row belongs to the interval [lo, hi) that holds it (the last one holds
            // its end too).
            let last = j + 1 == self.intervals.len();
            f64::from(u8::from(s >= lo && (s < hi || last && s <= hi)))
        }
    }

    /// The rows sub-frame `j` has a weight in: [first, end) (empty when none).
    pub fn rows(&self, j: usize) -> (u32, u32) {
        let h = self.timing.height;
        let first = (0..h).find(|&r| self.weight(j, r) > 0.0);
        match first {
            None => (0, 0),
            Some(f) => {
                let end = (f..h).find(|&r| !(self.weight(j, r) > 0.0)).unwrap_or(h);
                (f, end)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_rows_weights_sum_to_one_and_cover_its_exposure() {
        for (shutter, exposure, readout) in
            [(Shutter::Global, 0.008, 0.02), (Shutter::Rolling, 0.008, 0.02), (Shutter::Rolling, 0.0, 0.02)]
        {
            let t = Timing::new(shutter, exposure, readout, 480);
            let sf = t.subframes(1.0, 400.0, 0.5, 64);
            assert!(sf.len() > 1 && !sf.cut, "{}", sf.len());
            for row in [0, 1, 100, 239, 479] {
                let sum: f64 = (0..sf.len()).map(|j| sf.weight(j, row)).sum();
                assert!((sum - 1.0).abs() < 1e-9, "{shutter:?} row {row}: {sum}");
                // The weighted mean time is the row's mid-exposure: exactly for a global frame,
                // within half a sub-frame where a row's exposure starts or ends inside one.
                let mean: f64 = (0..sf.len()).map(|j| sf.weight(j, row) * sf.time(j)).sum();
                let half = 0.5 * (sf.intervals[0].1 - sf.intervals[0].0);
                let tol = if shutter == Shutter::Global { 1e-9 } else { half };
                assert!((mean - t.seen_at(row as f64, 1.0)).abs() <= tol + 1e-12, "{shutter:?} row {row}");
            }
        }
    }

    #[test]
    fn the_last_row_ends_at_the_readout_and_the_count_follows_the_motion() {
        let t = Timing::new(Shutter::Rolling, 0.005, 0.02, 400);
        assert!((t.row(399.0, 2.0).1 - 2.0).abs() < 1e-12);
        assert!((t.row(0.0, 2.0).0 - (2.0 - 0.005 - 0.02 * 399.0 / 400.0)).abs() < 1e-12);
        let g = Timing::new(Shutter::Global, 0.01, 0.02, 400);
        assert_eq!(g.readout, 0.0);
        // 100 px/s over 10 ms: 1 px, two sub-frames of 0.5 px.
        assert_eq!(g.subframes(1.0, 100.0, 0.5, 64).len(), 2);
        let cut = g.subframes(1.0, 1e6, 0.5, 16);
        assert_eq!((cut.len(), cut.cut), (16, true));
        assert!(Timing::new(Shutter::Global, 0.0, 0.02, 400).is_instant());
        assert!(!Timing::new(Shutter::Rolling, 0.0, 0.02, 400).is_instant());
    }
}
