//! Corner extraction: threshold, trace the brightest region's outer border (imageproc), reduce it
//! to a quadrilateral (Douglas–Peucker), then refine each side from sub-pixel edge points and
//! intersect the fitted lines. Corner 0 is the one nearest the dark mark on the face.
//!
//! The sub-pixel edge points use the area (coverage) of each row or column across the edge: for a
//! straight edge imaged by a sensor that integrates over its pixels, the normalized intensities
//! summed across the edge equal the inside length exactly, so the estimate has no bias from the
//! edge's position inside a pixel (unlike a gradient peak or a 50 % crossing).

use crate::setting::InvalidSetting;
use image::GrayImage;
use imageproc::contours::BorderType;

use super::contours::find_contours_with_threshold;
use imageproc::geometry::approximate_polygon_dp;
use imageproc::point::Point;
use nalgebra::{Point2, Vector2};

use super::tags::{self, Tag, DATA_CELLS, TAG_CELLS};
use crate::camera::PixelRect;

/// The target's mark, which tells corner 0 apart: a dark square on the top face, centred at
/// (`MARK_CENTRE`, `MARK_CENTRE`) of the face in unit-cube coordinates (corner 0 at (−½, −½), so a
/// quarter of the diagonal in from corner 0), `2 · MARK_HALF` of the side wide.
pub const MARK_CENTRE: f64 = -0.25;
pub const MARK_HALF: f64 = 0.08;

/// The four corners of the top face, in pixels (OpenCV convention), numbered as the README's "Frames and conventions" numbers them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quad {
    pub corners: [Point2<f64>; 4],
    /// RMS distance of the edge points from their fitted line, pixels: the largest over the four
    /// sides.
    pub edge_rms: f64,
    /// Brightness of the face and contrast to its surroundings, gray levels.
    pub face_level: f64,
    pub contrast: f64,
}

/// Why no corners were found. Each names what it saw.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DetectionFailure {
    #[error("no bright region in the image (threshold {threshold})")]
    NotFound { threshold: u8 },
    #[error("the face is too small: {area_px:.0} px² (at least {min_px:.0} px² needed)")]
    TooSmall { area_px: f64, min_px: f64 },
    #[error("the face touches the image border: partly out of view")]
    PartlyOutOfView,
    #[error("the face's outline has {vertices} corners, not 4: hidden in part (occluded) or not the cube")]
    Occluded { vertices: usize },
    #[error("the face's mark was not found, so corner 0 cannot be told apart")]
    MarkNotFound,
    #[error("the face's tag was not found or its bits match no code (within the family's correction): hidden in part, blurred, or too small to read")]
    TagNotRead,
    #[error("the face shows tag {found}, not tag {expected}")]
    WrongTag { found: u32, expected: u32 },
    #[error("too noisy: contrast {contrast:.1} gray levels, edge residual {edge_rms:.2} px")]
    TooNoisy { contrast: f64, edge_rms: f64 },
    #[error("the edge fit moved a corner {moved_px:.1} px from the outline (or out of the image): not a clean quadrilateral")]
    BadFit { moved_px: f64 },
    /// Corners handed to the loop that could not be the face (see `sim::given`).
    #[error("rejected: {why}")]
    Rejected { why: String },
}

/// Tuning of the detector.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// Binarization threshold for the coarse stage; None picks one automatically (Otsu above the median).
    pub threshold: Option<u8>,
    /// Smallest face area in pixels².
    pub min_area_px: f64,
    /// Douglas–Peucker tolerance as a fraction of the outline's perimeter.
    pub polygon_tolerance: f64,
    /// Half-width of the window across each edge, pixels.
    pub edge_window: i32,
    /// Extra margin around a predicted quadrilateral in tracking mode, pixels.
    pub track_margin_px: f64,
    /// Largest RMS edge residual accepted, pixels.
    pub max_edge_rms: f64,
    /// Smallest contrast between the face and its surroundings, gray levels.
    pub min_contrast: f64,
    /// Read the face's level on each scan line just inside the edge's window (over three
    /// lines, as the outside's is read just beyond it) rather than once for the whole face: for
    /// a face whose light varies, a shadow falling across it. Off by default.
    pub local_levels: bool,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            threshold: None,
            min_area_px: 150.0,
            polygon_tolerance: 0.03,
            edge_window: 2,
            track_margin_px: 12.0,
            max_edge_rms: 1.5,
            min_contrast: 25.0,
            local_levels: false,
        }
    }
}

impl DetectorConfig {
    /// Checks every value; the error's key is the field's name.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let bad = |k: &str, v: f64, m: &str| Err(InvalidSetting::new(k, v, m));
        if !(self.min_area_px.is_finite() && self.min_area_px >= 9.0) {
            return bad("min_area_px", self.min_area_px, "must be a face area of at least 9 px²");
        }
        if !(self.polygon_tolerance > 0.0 && self.polygon_tolerance < 0.25) {
            return bad(
                "polygon_tolerance",
                self.polygon_tolerance,
                "must lie in (0, 0.25) of the outline's perimeter",
            );
        }
        if !(1..=7).contains(&self.edge_window) {
            return bad("edge_window", self.edge_window as f64, "must be a whole number of pixels from 1 to 7");
        }
        if !(self.track_margin_px.is_finite() && (0.0..=200.0).contains(&self.track_margin_px)) {
            return bad("track_margin_px", self.track_margin_px, "must lie in [0, 200] px");
        }
        if !(self.max_edge_rms.is_finite() && self.max_edge_rms > 0.0) {
            return bad("max_edge_rms", self.max_edge_rms, "must be a positive residual in pixels");
        }
        if !(self.min_contrast.is_finite() && (0.0..255.0).contains(&self.min_contrast)) {
            return bad("min_contrast", self.min_contrast, "must lie in [0, 255) gray levels");
        }
        Ok(())
    }
}

/// The corner detector; keeps its scratch buffers, and the levels of the last face it found,
/// between frames.
#[derive(Debug, Clone, Default)]
pub struct CornerDetector {
    pub config: DetectorConfig,
    /// The tag on the face, when the face has one instead of the mark: the corners found are
    /// then its black square's, numbered by its code (`vision::tags`).
    pub tag: Option<Tag>,
    edge_points: Vec<(Vector2<f64>, f64)>,
    /// The threshold halfway between the last face found and its surroundings: tracking mode's
    /// threshold (a window's own histogram depends on how much of it the face fills).
    tracked_threshold: Option<u8>,
}

/// Where the levels of a tag's black square are sampled: halfway across its border cells, as a
/// fraction of the way out from its centre.
const TAG_BORDER_RING: f64 = 1.0 - 1.0 / TAG_CELLS as f64;

/// The projective map of the unit square onto the quadrilateral `q` ((0, 0) → q0, (1, 0) → q1,
/// (1, 1) → q2, (0, 1) → q3): a plane's image under a pinhole (Heckbert's square-to-quad).
fn square_to_quad(q: &[Vector2<f64>; 4]) -> impl Fn(f64, f64) -> Vector2<f64> {
    let (d1, d2, d3) = (q[1] - q[2], q[3] - q[2], q[0] - q[1] + q[2] - q[3]);
    let den = d1.x * d2.y - d2.x * d1.y;
    let (g, h) = if den.abs() > 0.0 {
        ((d3.x * d2.y - d2.x * d3.y) / den, (d1.x * d3.y - d3.x * d1.y) / den)
    } else {
        (0.0, 0.0)
    };
    let (a, b) = (q[1] - q[0] + q[1] * g, q[3] - q[0] + q[3] * h);
    let c = q[0];
    move |u, v| (a * u + b * v + c) / (g * u + h * v + 1.0)
}

/// A 3 × 3 box filter (edges clamped), rounded to the nearest level: the coarse stage's image.
/// It divides pixel noise by 3, so that heavy noise neither breaks the thresholded outline into
/// speckle nor moves its corners; the sub-pixel stage reads the unfiltered pixels.
#[expect(clippy::expect_used, reason = "the buffer is made width × height bytes above")]
pub fn box3(img: &GrayImage) -> GrayImage {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let src = img.as_raw();
    if w < 2 || h < 2 {
        return img.clone();
    }
    // Horizontal sums of three (the edge pixel counted twice), then vertical sums of three rows:
    // straight slices, so that the compiler vectorizes both passes.
    let mut rows = vec![0u16; w * h];
    for (r, out) in src.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        out[0] = 2 * r[0] as u16 + r[1] as u16;
        out[w - 1] = 2 * r[w - 1] as u16 + r[w - 2] as u16;
        for (o, ((a, b), c)) in out[1..w - 1].iter_mut().zip(r.iter().zip(&r[1..]).zip(&r[2..])) {
            *o = *a as u16 + *b as u16 + *c as u16;
        }
    }
    let mut data = vec![0u8; w * h];
    for y in 0..h {
        let (up, down) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let (a, b, c) = (&rows[up * w..(up + 1) * w], &rows[y * w..(y + 1) * w], &rows[down * w..(down + 1) * w]);
        for (o, ((a, b), c)) in data[y * w..(y + 1) * w].iter_mut().zip(a.iter().zip(b).zip(c)) {
            *o = ((a + b + c + 4) / 9) as u8;
        }
    }
    GrayImage::from_raw(w as u32, h as u32, data).expect("sized")
}

fn shoelace(p: &[Vector2<f64>]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].x * p[(i + 1) % n].y - p[(i + 1) % n].x * p[i].y).sum::<f64>() * 0.5
}

/// The automatic coarse threshold: halfway between the median (the surroundings) and the level
/// that the brightest `area / 2` pixels exceed (inside the face, which is the brightest surface
/// of the scene by design). Err(median) when nothing stands out from the median by `contrast`.
fn auto_threshold(pixels: &[u8], area: f64, contrast: f64) -> Result<u8, u8> {
    // Four histograms summed: consecutive equal pixels (most of an image) then do not wait on
    // each other's increments.
    let mut lanes = [[0u32; 256]; 4];
    let mut quads = pixels.chunks_exact(4);
    for q in &mut quads {
        for (lane, &p) in lanes.iter_mut().zip(q) {
            lane[p as usize] += 1;
        }
    }
    for &p in quads.remainder() {
        lanes[0][p as usize] += 1;
    }
    let mut hist = [0u32; 256];
    for (i, h) in hist.iter_mut().enumerate() {
        *h = lanes[0][i] + lanes[1][i] + lanes[2][i] + lanes[3][i];
    }
    let n = pixels.len() as u32;
    let (mut acc, mut median) = (0, 0);
    for (i, &c) in hist.iter().enumerate() {
        acc += c;
        if acc >= n / 2 {
            median = i;
            break;
        }
    }
    let want = ((area * 0.5) as u32).clamp(1, n);
    let (mut acc, mut bright) = (0, 255);
    for i in (0..256).rev() {
        acc += hist[i];
        if acc >= want {
            bright = i;
            break;
        }
    }
    if ((bright as f64) - (median as f64)) < contrast {
        return Err(median as u8);
    }
    Ok(((median + bright) / 2) as u8)
}

/// A 16-bit gray image: a sensor's digital numbers beyond 8 bits.
pub type Gray16Image = image::ImageBuffer<image::Luma<u16>, Vec<u16>>;

/// An image the sub-pixel stage reads: levels on the scale of 8-bit gray (0..255), from
/// 8-bit pixels or from a deeper sensor's.
pub trait Levels {
    fn width(&self) -> u32;
    fn height(&self) -> u32;
    /// The level of pixel (x, y), inside the image.
    fn level(&self, x: u32, y: u32) -> f64;
}

impl Levels for GrayImage {
    fn width(&self) -> u32 {
        self.width()
    }
    fn height(&self) -> u32 {
        self.height()
    }
    #[inline]
    fn level(&self, x: u32, y: u32) -> f64 {
        self.as_raw()[(y * self.width() + x) as usize] as f64
    }
}

/// Levels of a deeper image on the 8-bit scale (a 12-bit sensor's DN · 255 / 4095): what the
/// sub-pixel stage reads from a sensor of more than 8 bits, unrounded.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f32>,
}

impl LevelImage {
    /// The window `rect` of this image, which holds the part `held` of the camera's image.
    pub fn crop(&self, rect: &PixelRect, held: &PixelRect) -> LevelImage {
        let mut data = Vec::with_capacity(rect.area() as usize);
        for y in rect.y..rect.bottom() {
            let start = ((y - held.y) * held.width + (rect.x - held.x)) as usize;
            data.extend_from_slice(&self.data[start..start + rect.width as usize]);
        }
        LevelImage { width: rect.width, height: rect.height, data }
    }
}

impl Levels for LevelImage {
    fn width(&self) -> u32 {
        self.width
    }
    fn height(&self) -> u32 {
        self.height
    }
    #[inline]
    fn level(&self, x: u32, y: u32) -> f64 {
        self.data[(y * self.width + x) as usize] as f64
    }
}

/// Bilinear-free pixel access with clamping at the border.
#[inline]
fn px<L: Levels + ?Sized>(img: &L, x: i32, y: i32) -> f64 {
    let x = x.clamp(0, img.width() as i32 - 1) as u32;
    let y = y.clamp(0, img.height() as i32 - 1) as u32;
    img.level(x, y)
}

fn intersect(a: (Vector2<f64>, Vector2<f64>), b: (Vector2<f64>, Vector2<f64>)) -> Option<Vector2<f64>> {
    // Lines as point + direction.
    let (p, r) = a;
    let (q, s) = b;
    let den = r.x * s.y - r.y * s.x;
    if den.abs() < 1e-9 {
        return None;
    }
    let t = ((q - p).x * s.y - (q - p).y * s.x) / den;
    Some(p + r * t)
}

/// Total-least-squares line through points: (centroid, unit direction, RMS residual).
fn fit_line(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, Vector2<f64>, f64)> {
    let weighted: Vec<(Vector2<f64>, f64)> = points.iter().map(|p| (*p, 1.0)).collect();
    fit_weighted_line(&weighted)
}

/// One scan line's edge across the window `levels` (2·win + 1 pixels from the inside out,
/// centred on pixel `centre` of the line, the outside toward `out_dir`), between the face's
/// level `inside` and the level `outside` beyond it, under `noise`: the edge's position on the
/// line and its weight in the side's fit.
fn edge_on_line(
    levels: &[f64],
    inside: f64,
    outside: f64,
    noise: f64,
    win: i32,
    out_dir: i32,
    centre: i32,
) -> (f64, f64) {
    let range = inside - outside;
    // A pixel clearly darker than the outside level holds a third, darker surface (a
    // side face seen nearly edge-on, narrower than the window): the face's edge then
    // borders that surface, not the surroundings. Its darkest pixel is the level of
    // the surface beside the edge; the pixels from the inside up to it hold face and
    // that surface, those beyond it none of the face.
    let dip = outside - (3.0 * noise + 2.0) * range.signum();
    #[expect(clippy::expect_used, reason = "the window has 2·win + 1 ≥ 3 pixels")]
    let darkest = (0..levels.len()).min_by(|&a, &b| levels[a].total_cmp(&levels[b])).expect("a window");
    let (coverage, beside): (f64, f64) = if range > 0.0 && levels[darkest] < dip {
        let beside = levels[darkest];
        (levels[..darkest].iter().map(|l| (l - beside) / (inside - beside)).sum(), beside)
    } else {
        (levels.iter().map(|l| (l - outside) / range).sum(), outside)
    };
    // Inside toward −out_dir: the edge lies `coverage` pixels from the window's inner end.
    let edge =
        if out_dir > 0 { (centre - win) as f64 - 0.5 + coverage } else { (centre + win) as f64 + 0.5 - coverage };
    // In the narrow passes the edge lies in the line's pixel, so the pixel before it
    // must be at the face's level and the one beyond it at the level beside the face.
    // Where the one beyond is not, a third surface (a side face seen nearly edge-on,
    // or a step of the table's texture) borders the face on this line, and the
    // two-level model the coverage assumes does not hold; where either is far off
    // under noise, its noise (which carries no position) dominates the line's sum.
    // Such lines weigh less in the fit, by how far those pixels are off against the
    // noise.
    let weight = if win == 1 {
        let beyond = (levels[2] - beside) / (noise + 2.0);
        let before = (levels[0] - inside) / (noise + 2.0);
        1.0 / (1.0 + beyond * beyond + before * before)
    } else {
        1.0
    };
    (edge, weight)
}

/// The RMS distance of `points` from the line (c, dir): every point's, whatever its weight (a
/// weight lets a line with a third surface in its window pull less, never hides a ragged edge).
fn residual_rms(points: &[(Vector2<f64>, f64)], c: Vector2<f64>, dir: Vector2<f64>) -> f64 {
    let normal = Vector2::new(-dir.y, dir.x);
    (points.iter().map(|(p, _)| (p - c).dot(&normal).powi(2)).sum::<f64>() / points.len() as f64).sqrt()
}

/// Robust refits of the line (c, dir) through `points`: points beyond 3.5 robust standard
/// deviations (MAD) dropped, twice (noise spikes, the mark or a stray occluder inside the window).
fn robust_refit(
    points: &mut Vec<(Vector2<f64>, f64)>,
    mut c: Vector2<f64>,
    mut dir: Vector2<f64>,
) -> (Vector2<f64>, Vector2<f64>) {
    for _ in 0..2 {
        let normal = Vector2::new(-dir.y, dir.x);
        let mut residuals: Vec<f64> = points.iter().map(|(p, _)| (p - c).dot(&normal).abs()).collect();
        let mid = residuals.len() / 2;
        let mad = *residuals.select_nth_unstable_by(mid, f64::total_cmp).1 * 1.4826;
        let limit = (3.5 * mad).max(0.05);
        let before = points.len();
        points.retain(|(p, _)| (p - c).dot(&normal).abs() <= limit);
        if points.len() == before || points.len() < 3 {
            break;
        }
        match fit_weighted_line(points) {
            Some(fit) => (c, dir, _) = fit,
            None => break,
        }
    }
    (c, dir)
}

/// Weighted total-least-squares line through (point, weight) pairs: (weighted centroid, unit
/// direction, weighted RMS residual). None for fewer than three points or no weight.
fn fit_weighted_line(points: &[(Vector2<f64>, f64)]) -> Option<(Vector2<f64>, Vector2<f64>, f64)> {
    let total: f64 = points.iter().map(|(_, w)| w).sum();
    if points.len() < 3 || !(total > 0.0) {
        return None;
    }
    let c = points.iter().map(|(p, w)| p * *w).sum::<Vector2<f64>>() / total;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (p, w) in points {
        let d = p - c;
        sxx += w * d.x * d.x;
        sxy += w * d.x * d.y;
        syy += w * d.y * d.y;
    }
    // Direction of the largest eigenvalue of the scatter matrix.
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = Vector2::new(theta.cos(), theta.sin());
    let normal = Vector2::new(-dir.y, dir.x);
    let rms = (points.iter().map(|(p, w)| w * (p - c).dot(&normal).powi(2)).sum::<f64>() / total).sqrt();
    Some((c, dir, rms))
}

impl CornerDetector {
    pub fn new(config: DetectorConfig) -> Self {
        CornerDetector { config, tag: None, edge_points: Vec::new(), tracked_threshold: None }
    }

    /// A detector of the tag `tag` (None: of the mark).
    pub fn with_tag(mut self, tag: Option<Tag>) -> Self {
        self.tag = tag;
        self
    }

    /// The rings (fractions of the way out from the centre) on which the face's level is
    /// sampled: inside the mark's face, or on the white border around a tag.
    fn face_rings(&self) -> &'static [f64] {
        match self.tag {
            None => &[0.3, 0.55],
            // Halfway across the white border (the black square reaches `fraction` of the way).
            Some(t) if t.fraction <= 0.5 => &[0.75],
            Some(t) if t.fraction <= 0.7 => &[0.85],
            Some(_) => &[0.9],
        }
    }

    /// Detects the face in the whole image.
    pub fn detect(&mut self, img: &GrayImage) -> Result<Quad, DetectionFailure> {
        let r = self.find(std::borrow::Cow::Borrowed(img), None, 0, 0, true);
        self.note(&r);
        r
    }

    /// Tracking mode: searches only around `predicted` corners (in pixels), falling back to the
    /// whole image when the face is not found there.
    pub fn track(&mut self, img: &GrayImage, predicted: &[Point2<f64>; 4]) -> Result<Quad, DetectionFailure> {
        let (w, h) = (img.width(), img.height());
        #[expect(clippy::expect_used, reason = "a search over the whole image returns a result, found or not")]
        let r =
            self.attempt(img, None, PixelRect::full(w, h), w, h, Some(predicted)).expect("the whole image suffices");
        self.note(&r);
        r
    }

    /// The window that tracking mode searches around `predicted` corners in a `width × height`
    /// image: their bounding box with a margin of `track_margin_px` and a tenth of the
    /// quadrilateral's longer diagonal, clipped to the image. None when tracking would search
    /// the whole image (the prediction spans it, or leaves less than 9 × 9 pixels of it).
    pub fn track_window(&self, predicted: &[Point2<f64>; 4], width: u32, height: u32) -> Option<PixelRect> {
        // A tag's corners lie inside the face the search first finds: widen them to the face's.
        let grown;
        let predicted = match self.tag {
            Some(t) => {
                let c = predicted.iter().map(|p| p.coords).sum::<Vector2<f64>>() / 4.0;
                grown = predicted.map(|p| Point2::from(c + (p.coords - c) / t.fraction));
                &grown
            }
            None => predicted,
        };
        let m = self.config.track_margin_px
            + 0.1 * (predicted[0] - predicted[2]).norm().max((predicted[1] - predicted[3]).norm());
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in predicted {
            x0 = x0.min(p.x);
            y0 = y0.min(p.y);
            x1 = x1.max(p.x);
            y1 = y1.max(p.y);
        }
        let (w, h) = (width as f64, height as f64);
        if !((x1 - x0) < w && (y1 - y0) < h) {
            return None;
        }
        let rx0 = (x0 - m).floor().clamp(0.0, w - 1.0) as u32;
        let ry0 = (y0 - m).floor().clamp(0.0, h - 1.0) as u32;
        let rx1 = (x1 + m).ceil().clamp(0.0, w) as u32;
        let ry1 = (y1 + m).ceil().clamp(0.0, h) as u32;
        (rx1 > rx0 + 8 && ry1 > ry0 + 8).then(|| PixelRect::new(rx0, ry0, rx1 - rx0, ry1 - ry0))
    }

    /// What [`CornerDetector::track`] (with `predicted`) or [`CornerDetector::detect`]
    /// (without) finds in a `width × height` image of which `img` holds the window `rect`,
    /// without changing the detector: None when that needs pixels outside the window (the
    /// tracking window is not inside it, or the face was not found there and the whole image
    /// must be searched). `fine`: the levels of a part of the image (in the image's pixels,
    /// inside `rect`) from a sensor deeper than 8 bits, which the sub-pixel stage then reads (the
    /// coarse stage reads `img`, their 8-bit scaling); only the part searched is converted.
    pub(crate) fn attempt(
        &mut self,
        img: &GrayImage,
        fine: Option<&dyn Fn(&PixelRect) -> LevelImage>,
        rect: PixelRect,
        width: u32,
        height: u32,
        predicted: Option<&[Point2<f64>; 4]>,
    ) -> Option<Result<Quad, DetectionFailure>> {
        if let Some(window) = predicted.and_then(|p| self.track_window(p, width, height)) {
            if !rect.contains(&window) {
                return None;
            }
            #[expect(clippy::expect_used, reason = "the crop is the window’s width × height bytes")]
            let roi =
                GrayImage::from_raw(window.width, window.height, window.crop_from(img.as_raw(), &rect)).expect("sized");
            let levels = fine.map(|f| f(&window));
            if let Ok(q) = self.find(std::borrow::Cow::Owned(roi), levels, window.x, window.y, false) {
                return Some(Ok(q));
            }
        }
        (rect == PixelRect::full(width, height))
            .then(|| self.find(std::borrow::Cow::Borrowed(img), fine.map(|f| f(&rect)), 0, 0, true))
    }

    /// Keeps what tracking needs from a result: the threshold halfway between the face found
    /// and its surroundings.
    pub(crate) fn note(&mut self, result: &Result<Quad, DetectionFailure>) {
        if let Ok(q) = result {
            self.tracked_threshold = Some((q.face_level - 0.5 * q.contrast).round().clamp(1.0, 254.0) as u8);
        }
    }

    /// Detects the face inside one window of the image, `(x0, y0, width, height)` in pixels,
    /// reading no pixel outside it: the tracking mode's search. Its threshold is the one halfway
    /// between the last face found and its surroundings (the automatic one before any face was
    /// found), so it does not depend on how much of the window the face fills.
    pub fn detect_window(&mut self, img: &GrayImage, window: (u32, u32, u32, u32)) -> Result<Quad, DetectionFailure> {
        let (x0, y0, w, h) = window;
        let x0 = x0.min(img.width().saturating_sub(1));
        let y0 = y0.min(img.height().saturating_sub(1));
        let w = w.min(img.width() - x0);
        let h = h.min(img.height() - y0);
        let rect = PixelRect::new(x0, y0, w, h);
        #[expect(clippy::expect_used, reason = "the crop is the window’s width × height bytes")]
        let roi = GrayImage::from_raw(w, h, rect.crop_from(img.as_raw(), &PixelRect::full(img.width(), img.height())))
            .expect("sized");
        let r = self.find(std::borrow::Cow::Owned(roi), None, x0, y0, false);
        self.note(&r);
        r
    }

    /// Searches `roi`, the window of the image whose top-left pixel is (`x0`, `y0`) (the whole
    /// image when `full`), and returns the corners in the image's pixels.
    #[expect(clippy::expect_used, reason = "the loop tries at least one candidate and each failure sets first_failure")]
    fn find(
        &mut self,
        roi: std::borrow::Cow<GrayImage>,
        fine: Option<LevelImage>,
        x0: u32,
        y0: u32,
        full: bool,
    ) -> Result<Quad, DetectionFailure> {
        let cfg = self.config;
        let smooth = box3(&roi);
        let threshold = match (cfg.threshold, full, self.tracked_threshold) {
            (Some(t), _, _) => t,
            (None, false, Some(t)) => t,
            (None, _, _) => auto_threshold(smooth.as_raw(), cfg.min_area_px, cfg.min_contrast)
                .map_err(|threshold| DetectionFailure::NotFound { threshold })?,
        };
        let contours = find_contours_with_threshold(&smooth, threshold);
        // Candidates: the largest outer borders; the face is the first that passes every check
        // (a bright table square or a lit arm link may be larger, but has no mark or 4 corners).
        let mut candidates: Vec<(f64, usize)> = contours
            .iter()
            .enumerate()
            .filter(|(_, c)| c.border_type == BorderType::Outer && c.points.len() >= 8)
            .map(|(i, c)| {
                let pts: Vec<Vector2<f64>> = c.points.iter().map(|p| Vector2::new(p.x as f64, p.y as f64)).collect();
                (shoelace(&pts).abs(), i)
            })
            .collect();
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        let Some(&(largest, _)) = candidates.first() else {
            return Err(DetectionFailure::NotFound { threshold });
        };
        if largest < cfg.min_area_px {
            return Err(DetectionFailure::TooSmall { area_px: largest, min_px: cfg.min_area_px });
        }
        let mut first_failure = None;
        for &(area, i) in candidates.iter().take(4) {
            if area < cfg.min_area_px {
                break;
            }
            let found = match &fine {
                Some(f) => self.candidate(f, &contours[i].points),
                None => self.candidate(&*roi, &contours[i].points),
            };
            match found {
                Ok(mut q) => {
                    let offset = Vector2::new(x0 as f64, y0 as f64);
                    q.corners = q.corners.map(|c| c + offset);
                    return Ok(q);
                }
                Err(e) => {
                    first_failure.get_or_insert(e);
                }
            }
        }
        Err(first_failure.expect("one candidate was tried"))
    }

    /// Checks one outline and refines it into the face's corners, in the coordinates of `img`
    /// (the window searched).
    fn candidate<L: Levels + ?Sized>(&mut self, img: &L, points: &[Point<i32>]) -> Result<Quad, DetectionFailure> {
        let cfg = self.config;
        let (iw, ih) = (img.width() as i32, img.height() as i32);
        if points.iter().any(|p| p.x <= 0 || p.y <= 0 || p.x >= iw - 1 || p.y >= ih - 1) {
            return Err(DetectionFailure::PartlyOutOfView);
        }
        let perimeter: f64 =
            points.windows(2).map(|w| (((w[0].x - w[1].x).pow(2) + (w[0].y - w[1].y).pow(2)) as f64).sqrt()).sum();
        let poly: Vec<Point<i32>> = approximate_polygon_dp(points, (cfg.polygon_tolerance * perimeter).max(1.5), true);
        let mut coarse: Vec<Vector2<f64>> = poly.iter().map(|p| Vector2::new(p.x as f64, p.y as f64)).collect();
        if coarse.len() > 1 && (coarse[0] - coarse[coarse.len() - 1]).norm() < 1e-9 {
            coarse.pop();
        }
        // Douglas–Peucker keeps the outline's starting point, which may lie mid-side: drop
        // vertices that sit on the line through their neighbours.
        let tolerance = (cfg.polygon_tolerance * perimeter).max(1.5);
        while coarse.len() > 3 {
            let n = coarse.len();
            #[expect(clippy::expect_used, reason = "the polygon has more than three vertices here")]
            let flattest = (0..n)
                .map(|i| {
                    let (a, b, c) = (coarse[(i + n - 1) % n], coarse[i], coarse[(i + 1) % n]);
                    let d = c - a;
                    let dist = ((b - a).x * d.y - (b - a).y * d.x).abs() / d.norm().max(1e-9);
                    (dist, i)
                })
                .min_by(|x, y| x.0.total_cmp(&y.0))
                .expect("vertices");
            if flattest.0 >= tolerance {
                break;
            }
            coarse.remove(flattest.1);
        }
        if coarse.len() != 4 {
            return Err(DetectionFailure::Occluded { vertices: coarse.len() });
        }
        // Convexity: all turns of one sign.
        let turns: Vec<f64> = (0..4)
            .map(|i| {
                let (a, b, c) = (coarse[i], coarse[(i + 1) % 4], coarse[(i + 2) % 4]);
                let (u, v) = (b - a, c - b);
                u.x * v.y - u.y * v.x
            })
            .collect();
        if !(turns.iter().all(|&t| t > 0.0) || turns.iter().all(|&t| t < 0.0)) {
            return Err(DetectionFailure::Occluded { vertices: 4 });
        }
        // Order as the corners are numbered, seen from the front: 0→1→2→3 has negative shoelace area in (u, v).
        if shoelace(&coarse) > 0.0 {
            coarse.reverse();
        }
        // The fitted corners must stay inside the image and near the outline's (a fit on a
        // degenerate outline can put its lines' crossing far away; found by fuzzing). Checked
        // before every refinement too: a pass scans the sides' length, so a far crossing would
        // cost time and memory out of all proportion to the window (found by fuzzing: 7 s and
        // gigabytes for a 108 × 28 image).
        let side = (0..4).map(|k| (coarse[k] - coarse[(k + 1) % 4]).norm()).fold(f64::INFINITY, f64::min);
        let plausible = |corners: &[Vector2<f64>; 4]| {
            let moved = corners
                .iter()
                .map(|c| coarse.iter().map(|o| (c - o).norm()).fold(f64::INFINITY, f64::min))
                .fold(0.0, f64::max);
            let inside = corners.iter().all(|c| c.x >= 0.0 && c.y >= 0.0 && c.x <= iw as f64 && c.y <= ih as f64);
            if inside && moved <= (0.25 * side).max(3.0) {
                Ok(())
            } else {
                Err(DetectionFailure::BadFit { moved_px: moved })
            }
        };
        let mut corners = Self::fit_outline(points, &coarse).ok_or(DetectionFailure::Occluded { vertices: 4 })?;
        plausible(&corners)?;
        let mut result = None;
        // A wide window first (the coarse outline may be a pixel or two off), then a narrow one,
        // twice (the second from lines already within a fraction of a pixel, so that every
        // window holds its edge): the fewer outside pixels a window holds, the less texture
        // beside the face biases it.
        for win in [self.config.edge_window.clamp(2, 7), 1, 1] {
            let refined = self.refine(img, &corners, win, self.face_rings())?;
            corners = [refined.0[0], refined.0[1], refined.0[2], refined.0[3]];
            plausible(&corners)?;
            result = Some(refined);
        }
        #[expect(clippy::expect_used, reason = "the loop runs at least once and sets result")]
        let (_, edge_rms, face_level, contrast) = result.expect("refined");
        if contrast < cfg.min_contrast || edge_rms > cfg.max_edge_rms {
            return Err(DetectionFailure::TooNoisy { contrast, edge_rms });
        }
        if let Some(tag) = self.tag {
            let corners = self.tag_corners(img, &corners, face_level, &tag)?;
            return Ok(Quad { corners, edge_rms, face_level, contrast });
        }
        let noise = Self::face_level(img, &corners, self.face_rings()).1;
        let zero = self.mark_corner(img, &corners, face_level, noise)?;
        let c = |k: usize| {
            let p = corners[(zero + k) % 4];
            Point2::new(p.x, p.y)
        };
        Ok(Quad { corners: [c(0), c(1), c(2), c(3)], edge_rms, face_level, contrast })
    }

    /// Better coarse corners: a line through the outline's points along each side (away from the
    /// corners, where Douglas–Peucker may have cut), intersected. Good to about half a pixel, so
    /// that the sub-pixel windows sit on the edges.
    fn fit_outline(points: &[Point<i32>], coarse: &[Vector2<f64>]) -> Option<[Vector2<f64>; 4]> {
        let mut lines = Vec::with_capacity(4);
        let mut side = Vec::new();
        for k in 0..4 {
            let (a, b) = (coarse[k], coarse[(k + 1) % 4]);
            let d = b - a;
            let len2 = d.norm_squared();
            let normal = Vector2::new(-d.y, d.x) / len2.sqrt();
            side.clear();
            for p in points {
                let p = Vector2::new(p.x as f64, p.y as f64);
                let t = (p - a).dot(&d) / len2;
                if (0.2..=0.8).contains(&t) && (p - a).dot(&normal).abs() < 0.1 * len2.sqrt() + 3.0 {
                    side.push(p);
                }
            }
            let (c, dir, _) = fit_line(&side)?;
            lines.push((c, dir));
        }
        let mut out = [Vector2::zeros(); 4];
        for k in 0..4 {
            out[k] = intersect(lines[(k + 3) % 4], lines[k])?;
        }
        Some(out)
    }

    /// (level, noise σ): the median of 64 pixels on two rings inside the quadrilateral (at 0.3 and
    /// 0.55 of the way out from its centre), and their robust spread from the deviations below
    /// the median (1.4826 · their median). Only the lower half: the face is the brightest
    /// surface, and heavy noise clips its upper half at 255, which would shrink the spread.
    fn face_level<L: Levels + ?Sized>(img: &L, corners: &[Vector2<f64>; 4], rings: &[f64]) -> (f64, f64) {
        let c = corners.iter().sum::<Vector2<f64>>() / 4.0;
        let mut samples = Vec::with_capacity(64);
        let per_side = 16 / rings.len();
        for &scale in rings {
            for k in 0..4 {
                for t in 0..per_side {
                    let (a, b) = (corners[k], corners[(k + 1) % 4]);
                    let p = c + ((a + (b - a) * ((t as f64 + 0.5) / per_side as f64)) - c) * scale;
                    samples.push(px(img, p.x.round() as i32, p.y.round() as i32));
                }
            }
        }
        // (Selections, not sorts: the same order statistics for less.)
        let half = samples.len() / 2;
        let (below, &mut median, _) = samples.select_nth_unstable_by(half, f64::total_cmp);
        let mut deviations: Vec<f64> = below.iter().map(|s| median - s).collect();
        let mid = deviations.len() / 2;
        let (_, &mut spread, _) = deviations.select_nth_unstable_by(mid, f64::total_cmp);
        (median, 1.4826 * spread)
    }

    /// One refinement pass: sub-pixel edge points on each side, a line fit, the intersections.
    #[allow(clippy::type_complexity)]
    fn refine<L: Levels + ?Sized>(
        &mut self,
        img: &L,
        corners: &[Vector2<f64>; 4],
        win: i32,
        rings: &[f64],
    ) -> Result<([Vector2<f64>; 4], f64, f64, f64), DetectionFailure> {
        let (inside, noise) = Self::face_level(img, corners, rings);
        let mut lines = Vec::with_capacity(4);
        let (mut rms_max, mut contrast_sum) = (0.0f64, 0.0);
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            let d = b - a;
            let len = d.norm();
            // Negative shoelace area: the interior lies to the left of a→b in (u, v) with v down,
            // i.e. the outward normal is (d.y, −d.x)... check with the centroid to be safe.
            let centroid = corners.iter().sum::<Vector2<f64>>() / 4.0;
            let mut n = Vector2::new(d.y, -d.x) / len;
            if (centroid - a).dot(&n) > 0.0 {
                n = -n;
            }
            let margin = (win as f64 + 2.0).max(0.03 * len);
            self.edge_points.clear();
            let mut outside_sum = 0.0;
            let along_rows = n.x.abs() >= n.y.abs();
            // Scan lines: rows (edge mostly vertical) or columns (mostly horizontal).
            let (s0, s1) = if along_rows { (a.y.min(b.y), a.y.max(b.y)) } else { (a.x.min(b.x), a.x.max(b.x)) };
            let span = s1 - s0;
            let m = margin * span / len;
            let first = (s0 + m).ceil() as i32;
            let last = (s1 - m).floor() as i32;
            // +1 when the outside lies toward increasing coordinate.
            let out_dir = if along_rows { n.x.signum() as i32 } else { n.y.signum() as i32 };
            // The scan line's pixel on the line a→b, and the one just beyond the window outside.
            let centre_of = |s: i32| {
                let t = if along_rows { (s as f64 - a.y) / d.y } else { (s as f64 - a.x) / d.x };
                let c = a + d * t;
                if along_rows {
                    c.x.round() as i32
                } else {
                    c.y.round() as i32
                }
            };
            let beyond = |s: i32| {
                let o = centre_of(s) + out_dir * (win + 1);
                if along_rows {
                    px(img, o, s)
                } else {
                    px(img, s, o)
                }
            };
            // With `local_levels`, the face's level too from just inside the window, as the
            // outside's is read just beyond it.
            let within = |s: i32| {
                let o = centre_of(s) - out_dir * (win + 1);
                if along_rows {
                    px(img, o, s)
                } else {
                    px(img, s, o)
                }
            };
            let local = self.config.local_levels;
            let (mut before_in, mut this_in) = if local { (within(first - 1), within(first)) } else { (0.0, 0.0) };
            // The level beyond the window on the previous, this and the next scan line, slid along.
            let (mut before_line, mut this_line) = (beyond(first - 1), beyond(first));
            for s in first..=last {
                let next_line = beyond(s + 1);
                let beyond3 = [before_line, this_line, next_line];
                (before_line, this_line) = (this_line, next_line);
                let inside = if local {
                    let next_in = within(s + 1);
                    let level = (before_in + this_in + next_in) / 3.0;
                    (before_in, this_in) = (this_in, next_in);
                    level
                } else {
                    inside
                };
                let centre = centre_of(s);
                let sample = |o: i32| {
                    if along_rows {
                        px(img, centre + o, s)
                    } else {
                        px(img, s, centre + o)
                    }
                };
                // The outside level from the pixels just beyond the window, on this scan line
                // and its two neighbours: the surroundings may be textured, and a level from
                // further away biases the edge more than the extra noise costs; along the edge,
                // three lines divide the level's noise by √3.
                let outside = (beyond3[0] + beyond3[1] + beyond3[2]) / 3.0;
                let range = inside - outside;
                if range.abs() < 1.0 {
                    continue;
                }
                let mut buffer = [0.0f64; 16];
                let levels = &mut buffer[..(2 * win + 1) as usize];
                for (j, l) in levels.iter_mut().enumerate() {
                    *l = sample((j as i32 - win) * out_dir);
                }
                let levels = &*levels;
                let (edge, weight) = edge_on_line(levels, inside, outside, noise, win, out_dir, centre);
                outside_sum += outside;
                self.edge_points.push((
                    if along_rows { Vector2::new(edge, s as f64) } else { Vector2::new(s as f64, edge) },
                    weight,
                ));
            }
            let count = self.edge_points.len();
            let Some((mut c, mut dir, _)) = fit_weighted_line(&self.edge_points) else {
                return Err(DetectionFailure::TooSmall {
                    area_px: shoelace(corners).abs(),
                    min_px: self.config.min_area_px,
                });
            };
            let all_rms = residual_rms(&self.edge_points, c, dir);
            (c, dir) = robust_refit(&mut self.edge_points, c, dir);
            let rms = residual_rms(&self.edge_points, c, dir);
            // A side that keeps points on fewer than half its scan lines is no straight edge (a
            // ragged or broken outline), whatever line the rest fits. (Scan lines count, not
            // points: a line whose window held no edge gave none.)
            if 2 * self.edge_points.len() < (last - first + 1).max(0) as usize {
                return Err(DetectionFailure::TooNoisy {
                    contrast: inside - outside_sum / count as f64,
                    edge_rms: all_rms,
                });
            }
            rms_max = rms_max.max(rms);
            contrast_sum += inside - outside_sum / count as f64;
            lines.push((c, dir));
        }
        let mut out = [Vector2::zeros(); 4];
        for k in 0..4 {
            // Corner k joins side k−1 (from corner k−1 to k) and side k.
            out[k] = intersect(lines[(k + 3) % 4], lines[k]).ok_or(DetectionFailure::Occluded { vertices: 4 })?;
        }
        Ok((out, rms_max, inside, contrast_sum / 4.0))
    }

    /// The tag's corners inside the face `face` (ordered as the face's outline, white at level
    /// `white`), numbered by its code: its black square predicted from the face (the face's
    /// homography), refined edge by edge as the face is (the black border's level inside, the
    /// white border's outside), its 6 × 6 data cells read through the square's homography
    /// (each the mean over its inner half, against the level halfway between black and white),
    /// decoded in its four turns; the printed tag's top-left corner is corner 0, then the
    /// face's order.
    fn tag_corners<L: Levels + ?Sized>(
        &mut self,
        img: &L,
        face: &[Vector2<f64>; 4],
        white: f64,
        tag: &Tag,
    ) -> Result<[Point2<f64>; 4], DetectionFailure> {
        let cfg = self.config;
        let (lo, hi) = (0.5 - 0.5 * tag.fraction, 0.5 + 0.5 * tag.fraction);
        let to_face = square_to_quad(face);
        let predicted = [(lo, lo), (hi, lo), (hi, hi), (lo, hi)].map(|(u, v)| to_face(u, v));
        let side = (0..4).map(|k| (predicted[k] - predicted[(k + 1) % 4]).norm()).fold(f64::INFINITY, f64::min);
        let cell = side / TAG_CELLS as f64;
        if cell < 2.0 {
            return Err(DetectionFailure::TagNotRead);
        }
        let (iw, ih) = (img.width() as f64, img.height() as f64);
        let near = |corners: &[Vector2<f64>; 4]| {
            let moved = (0..4).map(|k| (corners[k] - predicted[k]).norm()).fold(0.0, f64::max);
            let inside = corners.iter().all(|c| c.x >= 0.0 && c.y >= 0.0 && c.x <= iw && c.y <= ih);
            if inside && moved <= (0.25 * side).max(3.0) {
                Ok(())
            } else {
                Err(DetectionFailure::BadFit { moved_px: moved })
            }
        };
        // The windows stay inside the black border (a cell wide) and the white border beyond.
        let mut corners = predicted;
        let mut found = None;
        let widest = (cell / 2.0).floor().clamp(1.0, self.config.edge_window.clamp(2, 7) as f64) as i32;
        for win in [widest, 1, 1] {
            let refined = self.refine(img, &corners, win, &[TAG_BORDER_RING])?;
            corners = refined.0;
            near(&corners)?;
            found = Some(refined);
        }
        #[expect(clippy::expect_used, reason = "the loop runs at least once and sets found")]
        let (_, edge_rms, black, contrast) = found.expect("refined");
        if -contrast < cfg.min_contrast || edge_rms > cfg.max_edge_rms {
            return Err(DetectionFailure::TooNoisy { contrast: -contrast, edge_rms });
        }
        // Rows from corner 0 toward corner 1, columns toward corner 3: the tag as the camera sees
        // it (the corners turn counter-clockwise on screen).
        let to_tag = square_to_quad(&corners);
        let k = ((cell / 2.0).ceil() as usize).clamp(1, 4);
        let threshold = 0.5 * (black + white);
        let n = TAG_CELLS as f64;
        let mut bits = 0u64;
        for r in 0..DATA_CELLS {
            for c in 0..DATA_CELLS {
                let mut sum = 0.0;
                for i in 0..k {
                    for j in 0..k {
                        let (a, b) = ((i as f64 + 0.5) / k as f64 - 0.5, (j as f64 + 0.5) / k as f64 - 0.5);
                        let p = to_tag((r as f64 + 1.5 + 0.5 * a) / n, (c as f64 + 1.5 + 0.5 * b) / n);
                        sum += px(img, p.x.round() as i32, p.y.round() as i32);
                    }
                }
                if sum / (k * k) as f64 > threshold {
                    bits |= 1 << (35 - (DATA_CELLS * r + c));
                }
            }
        }
        let family = tags::tag36h11();
        let decoded = family.decode(bits).ok_or(DetectionFailure::TagNotRead)?;
        if decoded.id != tag.id {
            return Err(DetectionFailure::WrongTag { found: decoded.id, expected: tag.id });
        }
        // The read grid's corners (top-left, top-right, bottom-right, bottom-left) are the
        // square's 0, 3, 2, 1.
        let zero = [0, 3, 2, 1][decoded.turns as usize];
        Ok(std::array::from_fn(|k| Point2::from(corners[(zero + k) % 4])))
    }

    /// The corner whose mark is there: the mean level of the inner part of each corner's mark
    /// square (a quarter of the diagonal in from the corner, 16 % of the side wide), compared
    /// over the four corners. Averaging over the mark's area, rather than thresholding single
    /// pixels, keeps the test at heavy noise: one corner's square must be darker than the other
    /// three by a clear margin, both against the face's contrast and against the noise of the
    /// means; two dark squares (an occluder over the face) or none (the mark hidden) fail.
    fn mark_corner<L: Levels + ?Sized>(
        &self,
        img: &L,
        corners: &[Vector2<f64>; 4],
        face: f64,
        noise: f64,
    ) -> Result<usize, DetectionFailure> {
        let side = (0..4).map(|k| (corners[k] - corners[(k + 1) % 4]).norm()).sum::<f64>() / 4.0;
        // Samples per axis over the inner 75 % of the mark, about one per pixel.
        let k = ((0.12 * side).ceil() as usize).clamp(2, 12);
        let at = |u: f64, v: f64| {
            // Bilinear map of the unit square onto the quadrilateral.
            let p = corners[0] * ((1.0 - u) * (1.0 - v))
                + corners[1] * (u * (1.0 - v))
                + corners[2] * (u * v)
                + corners[3] * ((1.0 - u) * v);
            px(img, p.x.round() as i32, p.y.round() as i32)
        };
        let half = 0.75 * MARK_HALF;
        let centre = 0.5 + MARK_CENTRE;
        let means: [f64; 4] = std::array::from_fn(|m| {
            let (cu, cv) =
                [(centre, centre), (1.0 - centre, centre), (1.0 - centre, 1.0 - centre), (centre, 1.0 - centre)][m];
            let mut sum = 0.0;
            for i in 0..k {
                for j in 0..k {
                    let (a, b) = ((i as f64 + 0.5) / k as f64, (j as f64 + 0.5) / k as f64);
                    sum += at(cu + half * (2.0 * a - 1.0), cv + half * (2.0 * b - 1.0));
                }
            }
            sum / (k * k) as f64
        });
        let mut order = [0, 1, 2, 3];
        order.sort_by(|&a, &b| means[a].total_cmp(&means[b]));
        let (dark, second) = (means[order[0]], means[order[1]]);
        // The mark reflects a tenth of what the face does: it must stand 30 % of the face's
        // level below the next darkest square and below the face, and the gap must be many
        // times the noise of a mean over k² pixels.
        let noise_of_mean = noise.max(1.0) / k as f64;
        let gap = second - dark;
        if gap < (0.3 * face).max(8.0 * noise_of_mean) || face - dark < 0.3 * face || face - second > 0.3 * face {
            return Err(DetectionFailure::MarkNotFound);
        }
        Ok(order[0])
    }
}
