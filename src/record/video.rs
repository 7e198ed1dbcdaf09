//! A run to watch (`run --video`): an animated GIF of the overview camera beside both eyes, with
//! the measured corners (green crosses) and, while the cameras servo, their goals (red circles)
//! drawn on the eyes and the
//! time, phase, stage and feature error written above, at 10 frames a second and half the
//! cameras' resolution (small enough to attach to an issue); and `montage.png`, a still of the
//! run's first frame, the first frame of each later phase and its last.

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, GrayImage, RgbImage, RgbaImage};
use plotters::prelude::*;

use crate::servo::POINTS;
use crate::sim::plan::CornerPixels;
use crate::sim::run::StepRecord;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const STRIP: u32 = 28;
const FPS: f64 = 10.0;

/// Half a camera image's size (2 × 2 averages), as RGB.
fn half_gray(img: &GrayImage) -> RgbImage {
    let (w, h) = (img.width() / 2, img.height() / 2);
    RgbImage::from_fn(w, h, |x, y| {
        let s: u32 = [(0, 0), (1, 0), (0, 1), (1, 1)]
            .iter()
            .map(|(dx, dy)| img.get_pixel(2 * x + dx, 2 * y + dy)[0] as u32)
            .sum();
        let g = ((s + 2) / 4) as u8;
        image::Rgb([g, g, g])
    })
}

fn half_rgba(img: &RgbaImage) -> RgbImage {
    let (w, h) = (img.width() / 2, img.height() / 2);
    RgbImage::from_fn(w, h, |x, y| {
        let mut c = [0u32; 3];
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let p = img.get_pixel(2 * x + dx, 2 * y + dy);
            for k in 0..3 {
                c[k] += p[k] as u32;
            }
        }
        image::Rgb(c.map(|v| ((v + 2) / 4) as u8))
    })
}

/// Writes the animation as the run goes, and the montage at its end.
pub struct VideoWriter {
    encoder: GifEncoder<super::NamedFile>,
    every: usize,
    /// The montage's frames: the first, the first of each later phase, the last.
    stills: Vec<RgbImage>,
    last: Option<RgbImage>,
    phase: Option<&'static str>,
    frames: usize,
}

impl VideoWriter {
    /// Starts `path` (a .gif) for a run of control period `dt`.
    pub fn begin(path: &Path, dt: f64) -> std::io::Result<Self> {
        let file = super::NamedFile::create(path)?;
        let mut encoder = GifEncoder::new_with_speed(file, 20);
        encoder.set_repeat(Repeat::Infinite).map_err(std::io::Error::other)?;
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
        });
        Ok(VideoWriter {
            encoder,
            every: ((1.0 / (FPS * dt)).round() as usize).max(1),
            stills: Vec::new(),
            last: None,
            phase: None,
            frames: 0,
        })
    }

    /// Whether step `k`, in `phase`, goes into the animation or the montage.
    pub fn wants(&self, k: usize, phase: &str) -> bool {
        k.is_multiple_of(self.every) || self.phase != Some(phase)
    }

    /// Adds step `k` (kept if it falls on the animation's frame rate, or starts a phase).
    pub fn push(
        &mut self,
        k: usize,
        eyes: (&GrayImage, &GrayImage),
        external: &RgbaImage,
        record: &StepRecord,
        goal: &CornerPixels,
    ) -> std::io::Result<()> {
        if !self.wants(k, record.phase.as_str()) {
            return Ok(());
        }
        let new_phase = self.phase != Some(record.phase.as_str());
        let panel = compose(eyes, external, record, goal).map_err(|e| std::io::Error::other(e.to_string()))?;
        if new_phase {
            self.phase = Some(record.phase.as_str());
            self.stills.push(panel.clone());
        }
        if k.is_multiple_of(self.every) {
            let rgba = image::DynamicImage::ImageRgb8(panel.clone()).into_rgba8();
            let delay = Delay::from_numer_denom_ms((1000.0 / FPS) as u32, 1);
            self.encoder.encode_frame(image::Frame::from_parts(rgba, 0, 0, delay)).map_err(std::io::Error::other)?;
            self.frames += 1;
        }
        self.last = Some(panel);
        Ok(())
    }

    /// Ends the animation and writes the montage (two columns) to `montage`. Returns the
    /// number of frames in the animation.
    pub fn finish(mut self, montage: &Path) -> std::io::Result<usize> {
        if let Some(last) = self.last.take() {
            self.stills.push(last);
        }
        drop(self.encoder);
        if let Some(first) = self.stills.first() {
            let (w, h) = first.dimensions();
            let cols = 2u32.min(self.stills.len() as u32);
            let rows = (self.stills.len() as u32).div_ceil(cols);
            let mut sheet = RgbImage::from_pixel(cols * w, rows * h, image::Rgb([255, 255, 255]));
            for (i, s) in self.stills.iter().enumerate() {
                image::imageops::replace(&mut sheet, s, ((i as u32 % cols) * w) as i64, ((i as u32 / cols) * h) as i64);
            }
            super::save_png(montage, &sheet)?;
        }
        Ok(self.frames)
    }
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// The overview, the left and the right eye side by side under a strip of text.
fn compose(
    eyes: (&GrayImage, &GrayImage),
    external: &RgbaImage,
    r: &StepRecord,
    goal: &CornerPixels,
) -> Result<RgbImage, Box<dyn std::error::Error>> {
    let (ext, left, right) = (half_rgba(external), half_gray(eyes.0), half_gray(eyes.1));
    let (pw, ph) = left.dimensions();
    let (ew, eh) = ext.dimensions();
    let (w, h) = (ew + 2 * pw, STRIP + ph.max(eh));
    let mut canvas = RgbImage::from_pixel(w, h, image::Rgb([24, 26, 30]));
    image::imageops::replace(&mut canvas, &ext, 0, STRIP as i64);
    image::imageops::replace(&mut canvas, &left, ew as i64, STRIP as i64);
    image::imageops::replace(&mut canvas, &right, (ew + pw) as i64, STRIP as i64);
    let mut buffer = canvas.into_raw();
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        let err = if r.err_px.is_finite() { format!("{:.1} px", r.err_px) } else { "—".into() };
        let text = format!("t = {:5.2} s   {}   stage {}   feature error {}", r.t, r.phase.as_str(), r.stage, err);
        root.draw(&Text::new(text, (8, 5), ("sans-serif", 17).into_font().color(&WHITE)))?;
        let draw_eye = |cam: usize, x0: i32| -> DrawResult {
            for i in 0..POINTS {
                let at = |u: f64, v: f64| (x0 + (0.5 * u).round() as i32, STRIP as i32 + (0.5 * v).round() as i32);
                let (gu, gv) = (goal[i][2 * cam], goal[i][2 * cam + 1]);
                if r.phase.looking() && gu.is_finite() && gv.is_finite() {
                    root.draw(&Circle::new(at(gu, gv), 4, RGBColor(230, 60, 50).stroke_width(2)))?;
                }
                let (mu, mv) = (r.measured[i][2 * cam], r.measured[i][2 * cam + 1]);
                if mu.is_finite() && mv.is_finite() {
                    let (x, y) = at(mu, mv);
                    let green = RGBColor(60, 220, 90).stroke_width(2);
                    root.draw(&PathElement::new(vec![(x - 4, y), (x + 4, y)], green))?;
                    root.draw(&PathElement::new(vec![(x, y - 4), (x, y + 4)], green))?;
                }
            }
            Ok(())
        };
        draw_eye(0, ew as i32)?;
        draw_eye(1, (ew + pw) as i32)?;
        root.present()?;
    }
    Ok(RgbImage::from_raw(w, h, buffer).ok_or("canvas size")?)
}
