//! Where features come from: the pixel pipeline (the default) or an ideal source (exact
//! projections plus optional noise), behind one interface a user can implement with a detector of
//! their own.

use crate::setting::InvalidSetting;
use image::GrayImage;
use nalgebra::Point2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::corners::{CornerDetector, DetectionFailure, DetectorConfig, Gray16Image, LevelImage, Quad};
use super::stereo::{match_stereo, MatchFailure, RowTolerance};
use crate::camera::remap::Remap;
use crate::camera::{Intrinsics, PixelRect, StereoRig};

/// Exact projections of the four corners into both images, pixels (None where a corner is behind
/// a camera or outside its image). The ideal source measures from these; the pixel pipeline
/// never looks at them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    pub left: [Option<Point2<f64>>; 4],
    pub right: [Option<Point2<f64>>; 4],
}

/// What a feature source measured in one stereo frame, pixels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StereoMeasurement {
    pub left: [Option<Point2<f64>>; 4],
    pub right: [Option<Point2<f64>>; 4],
    /// Why an image gave no corners.
    pub left_failure: Option<DetectionFailure>,
    pub right_failure: Option<DetectionFailure>,
    /// Pairs that matching rejected (their features are removed from both images).
    pub rejected: [Option<MatchFailure>; 4],
}

/// A source of image features. It is `Send`, so that a run (and the simulator that owns the
/// source) can move to another thread: a sweep's worker, a Python thread.
///
/// ```
/// use stereo_servo::vision::{FeatureSource, StereoMeasurement, Truth};
///
/// /// A detector of your own: here, one that always reports the image centre.
/// struct Centre;
/// impl FeatureSource for Centre {
///     fn name(&self) -> &str { "centre" }
///     fn measure(
///         &mut self,
///         _left: Option<&image::GrayImage>,
///         _right: Option<&image::GrayImage>,
///         _truth: &Truth,
///     ) -> StereoMeasurement {
///         let c = Some(nalgebra::Point2::new(319.5, 239.5));
///         StereoMeasurement { left: [c; 4], right: [c; 4], ..Default::default() }
///     }
/// }
/// let m = Centre.measure(None, None, &Truth::default());
/// assert_eq!(m.left[0].unwrap().x, 319.5);
/// ```
pub trait FeatureSource: Send {
    /// A short name for summaries.
    fn name(&self) -> &str;
    /// Whether the simulator must render images for this source (false skips rendering).
    fn needs_images(&self) -> bool {
        true
    }
    /// Measures the corners in one stereo frame.
    fn measure(&mut self, left: Option<&GrayImage>, right: Option<&GrayImage>, truth: &Truth) -> StereoMeasurement;

    /// Measures the corners in a stereo frame of a sensor deeper than 8 bits: `left` and
    /// `right` its images scaled to 8 bits (DN · 255 / (2^bits − 1), rounded), `deep` its
    /// digital numbers. The default measures the 8-bit images; the pixel pipeline reads the
    /// digital numbers in its sub-pixel stage.
    fn measure_deep(
        &mut self,
        left: Option<&GrayImage>,
        right: Option<&GrayImage>,
        deep: [Option<Deep>; 2],
        truth: &Truth,
    ) -> StereoMeasurement {
        let _ = deep;
        self.measure(left, right, truth)
    }

    /// The part of each image (left, right) that the next [`FeatureSource::measure`] will
    /// read, where the source knows it before the frame exists (a tracker searching around
    /// its last corners); None for the whole image (the default). A simulator then renders
    /// only these areas of interest and calls [`FeatureSource::measure_windows`].
    fn areas_of_interest(&self) -> [Option<PixelRect>; 2] {
        [None, None]
    }

    /// Measures from a window of each image, each holding at least its area of interest (or
    /// the whole image): exactly what [`FeatureSource::measure`] would measure from the whole
    /// images. None when the windows are not enough after all (the tracker lost the face and
    /// must search the whole image): then the source is unchanged, and the caller measures
    /// the whole images. The default never measures from windows.
    fn measure_windows(&mut self, left: ImageWindow, right: ImageWindow, truth: &Truth) -> Option<StereoMeasurement> {
        let _ = (left, right, truth);
        None
    }
}

/// A window of a camera's image: `image` holds the pixels of `rect` of it (and `deep`, from a
/// sensor deeper than 8 bits, its digital numbers there; `image` then holds them scaled to 8
/// bits).
#[derive(Debug, Clone, Copy)]
pub struct ImageWindow<'a> {
    pub image: &'a GrayImage,
    pub rect: PixelRect,
    pub deep: Option<Deep<'a>>,
}

impl<'a> ImageWindow<'a> {
    /// An 8-bit window.
    pub fn new(image: &'a GrayImage, rect: PixelRect) -> Self {
        ImageWindow { image, rect, deep: None }
    }
}

/// A sensor's digital numbers, `bits` deep, as 16-bit samples.
#[derive(Debug, Clone, Copy)]
pub struct Deep<'a> {
    pub image: &'a Gray16Image,
    pub bits: u32,
}

impl Deep<'_> {
    /// The levels on the 8-bit scale (DN · 255 / (2^bits − 1)), unrounded.
    pub fn levels(&self) -> LevelImage {
        let (w, h) = self.image.dimensions();
        self.levels_in(&PixelRect::full(w, h), &PixelRect::full(w, h))
    }

    /// The levels of the part `part` of the camera's image, this image holding the part `held`.
    pub fn levels_in(&self, part: &PixelRect, held: &PixelRect) -> LevelImage {
        let scale = 255.0 / ((1u32 << self.bits) - 1) as f32;
        let raw = self.image.as_raw();
        let mut data = Vec::with_capacity(part.area() as usize);
        for y in part.y..part.bottom() {
            let start = ((y - held.y) * held.width + (part.x - held.x)) as usize;
            data.extend(raw[start..start + part.width as usize].iter().map(|&v| f32::from(v) * scale));
        }
        LevelImage { width: part.width, height: part.height, data }
    }
}

/// The pixel pipeline: corner detection in each image (tracking around the last corners, full
/// detection as the fallback), then left–right matching.
pub struct PixelPipeline {
    rig: StereoRig,
    cameras: [CameraVision; 2],
    pub row_tolerance: RowTolerance,
}

/// One camera's part of the pipeline: its detector and last corners, and, with a distorted lens
/// model, the rectification to a pinhole image (straight edges stay straight there; the corners
/// are mapped back to raw pixels).
struct CameraVision {
    intrinsics: Intrinsics,
    detector: CornerDetector,
    previous: Option<[Point2<f64>; 4]>,
    rectify: Option<(Remap, GrayImage)>,
}

impl CameraVision {
    /// What this camera's detector finds in `window` of a `width × height` image (tracking
    /// around the last corners, else detecting), without changing it: None when that needs
    /// pixels outside the window. With a lens to rectify, only the whole image will do.
    fn attempt(&mut self, window: ImageWindow, width: u32, height: u32) -> Option<Result<Quad, DetectionFailure>> {
        let full = PixelRect::full(width, height);
        if window.image.dimensions() != (window.rect.width, window.rect.height) || !full.contains(&window.rect) {
            return None;
        }
        if window.deep.is_some_and(|d| d.image.dimensions() != window.image.dimensions()) {
            return None;
        }
        // A deeper sensor's levels: of the part searched (converted when asked for), or, with a
        // lens to rectify, of the whole rectified image.
        let mut rectified: Option<LevelImage> = None;
        let (img, rect) = match &mut self.rectify {
            Some(_) if window.rect != full => return None,
            Some((remap, out)) => {
                remap.apply(window.image.as_raw(), out);
                rectified = window.deep.map(|d| {
                    let raw = d.levels_in(&full, &full);
                    let mut data = vec![0.0; raw.data.len()];
                    remap.apply_levels(&raw.data, &mut data);
                    LevelImage { data, ..raw }
                });
                (&*out, full)
            }
            None => (window.image, window.rect),
        };
        let held = window.rect;
        let levels_of = |part: &PixelRect| match (&rectified, window.deep) {
            (Some(r), _) => r.crop(part, &full),
            (None, Some(d)) => d.levels_in(part, &held),
            (None, None) => LevelImage { width: 0, height: 0, data: Vec::new() },
        };
        let fine: Option<&dyn Fn(&PixelRect) -> LevelImage> = window.deep.map(|_| &levels_of as _);
        self.detector.attempt(img, fine, rect, width, height, self.previous.as_ref())
    }

    /// Keeps a result for the next frame's tracking and returns its corners in the raw image.
    fn commit(&mut self, result: Result<Quad, DetectionFailure>) -> Result<[Point2<f64>; 4], DetectionFailure> {
        self.detector.note(&result);
        self.previous = result.as_ref().ok().map(|q| q.corners);
        let intr = self.intrinsics;
        result.map(|q| match &self.rectify {
            // Rectified pinhole pixels back to the raw (distorted) image.
            Some(_) => q.corners.map(|p| {
                let n = nalgebra::Vector2::new((p.x - intr.cx) / intr.fx, (p.y - intr.cy) / intr.fy);
                intr.pixel_from_normalized(n)
            }),
            None => q.corners,
        })
    }

    /// Detects in a whole image (with its digital numbers, from a deeper sensor).
    fn detect(&mut self, img: &GrayImage, deep: Option<Deep>) -> Result<[Point2<f64>; 4], DetectionFailure> {
        let (w, h) = (img.width(), img.height());
        let window = ImageWindow { image: img, rect: PixelRect::full(w, h), deep };
        #[expect(clippy::expect_used, reason = "a search over the whole image returns a result, found or not")]
        let result = self.attempt(window, w, h).expect("the whole image suffices");
        self.commit(result)
    }

    /// The window the next frame's search reads, when it is not the whole image.
    fn area_of_interest(&self) -> Option<PixelRect> {
        if self.rectify.is_some() {
            return None;
        }
        let p = self.previous.as_ref()?;
        self.detector.track_window(p, self.intrinsics.width, self.intrinsics.height)
    }
}

impl PixelPipeline {
    /// `rig` is the controller's model of the cameras (used to undistort for matching);
    /// `row_tolerance` how far apart in rows a pair may lie (see [`RowTolerance`]).
    pub fn new(rig: StereoRig, config: DetectorConfig, row_tolerance: RowTolerance) -> Self {
        let distorted = !rig.left.distortion.is_zero() || !rig.right.distortion.is_zero();
        let cameras = [0, 1].map(|c| {
            let cam = rig.camera(c);
            CameraVision {
                intrinsics: *cam,
                detector: CornerDetector::new(config),
                previous: None,
                rectify: distorted.then(|| (Remap::rectifying(cam), GrayImage::new(cam.width, cam.height))),
            }
        });
        PixelPipeline { rig, cameras, row_tolerance }
    }

    /// The pipeline for a face with the tag `tag` instead of the mark (None: the mark).
    pub fn with_tag(mut self, tag: Option<crate::vision::tags::Tag>) -> Self {
        for c in &mut self.cameras {
            c.detector.tag = tag;
        }
        self
    }
}

impl FeatureSource for PixelPipeline {
    fn name(&self) -> &str {
        "pixels"
    }

    fn measure(&mut self, left: Option<&GrayImage>, right: Option<&GrayImage>, _truth: &Truth) -> StereoMeasurement {
        // (Searching the two images on two threads is slower in the simulator, whose next frame
        // renders on the renderer's threads meanwhile.)
        let [cam_left, cam_right] = &mut self.cameras;
        let l = left.map(|img| cam_left.detect(img, None));
        let r = right.map(|img| cam_right.detect(img, None));
        self.finish(l, r)
    }

    fn measure_deep(
        &mut self,
        left: Option<&GrayImage>,
        right: Option<&GrayImage>,
        deep: [Option<Deep>; 2],
        _truth: &Truth,
    ) -> StereoMeasurement {
        let [cam_left, cam_right] = &mut self.cameras;
        let l = left.map(|img| cam_left.detect(img, deep[0]));
        let r = right.map(|img| cam_right.detect(img, deep[1]));
        self.finish(l, r)
    }

    fn areas_of_interest(&self) -> [Option<PixelRect>; 2] {
        [self.cameras[0].area_of_interest(), self.cameras[1].area_of_interest()]
    }

    fn measure_windows(&mut self, left: ImageWindow, right: ImageWindow, _truth: &Truth) -> Option<StereoMeasurement> {
        // Both cameras' searches first, then both kept: a frame whose right image needs the
        // whole image leaves the left camera's tracker as it was too.
        let [cam_left, cam_right] = &mut self.cameras;
        let l = cam_left.attempt(left, cam_left.intrinsics.width, cam_left.intrinsics.height)?;
        let r = cam_right.attempt(right, cam_right.intrinsics.width, cam_right.intrinsics.height)?;
        let (l, r) = (cam_left.commit(l), cam_right.commit(r));
        Some(self.finish(Some(l), Some(r)))
    }
}

impl PixelPipeline {
    /// The measurement from each camera's corners (or why it found none), after left–right
    /// matching.
    fn finish(
        &self,
        l: Option<Result<[Point2<f64>; 4], DetectionFailure>>,
        r: Option<Result<[Point2<f64>; 4], DetectionFailure>>,
    ) -> StereoMeasurement {
        let mut m = StereoMeasurement::default();
        for (result, out, failure) in [(l, &mut m.left, &mut m.left_failure), (r, &mut m.right, &mut m.right_failure)] {
            match result {
                Some(Ok(c)) => *out = c.map(Some),
                Some(Err(e)) => *failure = Some(e),
                None => {}
            }
        }
        for (i, r) in match_stereo(&self.rig, &m.left, &m.right, &self.row_tolerance).into_iter().enumerate() {
            if let Some(Err(e)) = r {
                m.rejected[i] = Some(e);
                m.left[i] = None;
                m.right[i] = None;
            }
        }
        m
    }
}

/// Exact projections plus seeded Gaussian noise of σ pixels, for comparisons.
pub struct IdealSource {
    rng: ChaCha8Rng,
    noise: Option<Normal<f64>>,
}

impl IdealSource {
    pub fn new(sigma_px: f64, seed: u64) -> Result<Self, InvalidSetting> {
        if !(sigma_px >= 0.0 && sigma_px.is_finite()) {
            return Err(InvalidSetting::new(
                "vision.ideal_noise_px",
                sigma_px,
                "must be a non-negative noise σ in pixels",
            ));
        }
        Ok(IdealSource {
            rng: ChaCha8Rng::seed_from_u64(seed),
            #[expect(clippy::expect_used, reason = "σ > 0 here, which Normal::new accepts")]
            noise: (sigma_px > 0.0).then(|| Normal::new(0.0, sigma_px).expect("σ > 0")),
        })
    }
}

impl FeatureSource for IdealSource {
    fn name(&self) -> &str {
        "ideal"
    }

    fn needs_images(&self) -> bool {
        false
    }

    fn measure(&mut self, _left: Option<&GrayImage>, _right: Option<&GrayImage>, truth: &Truth) -> StereoMeasurement {
        let mut m = StereoMeasurement { left: truth.left, right: truth.right, ..Default::default() };
        if let Some(n) = self.noise {
            for p in m.left.iter_mut().chain(m.right.iter_mut()).flatten() {
                p.x += n.sample(&mut self.rng);
                p.y += n.sample(&mut self.rng);
            }
        }
        m
    }
}
