//! The cameras as the step sees them: rendering, the lens, sensor noise and the frame rendered
//! ahead, behind one type that hands the step two gray images and the exact projections.

use image::{GrayImage, RgbaImage};
use nalgebra::{Isometry3, Point3, Vector3};

use super::error::SimError;
use super::plan::{sight, CornerPixels};
use crate::camera::lens::Vignetting;
use crate::camera::sensor::{Sensor, SensorModel};
use crate::camera::{remap::Remap, Intrinsics, PixelRect, StereoRig, SubFrames, Timing};
use crate::render::{sensor::PixelNoise, PixelFormat, RenderConfig, Renderer, Scene, Submission, ViewId};
use crate::scenario::Scenario;
use crate::servo::POINTS;
use crate::vision::{Gray16Image, Truth};

struct Views {
    left: ViewId,
    right: ViewId,
    external: Option<ViewId>,
    /// Colour images of the two eyes (left, right), when asked for.
    color: Option<(ViewId, ViewId)>,
    /// What the eye views render with (the pinhole camera, before any lens remap).
    eye: RenderConfig,
}

/// The views a frame renders, each with its world-from-camera pose (optical frame).
type ViewList = Vec<(ViewId, Isometry3<f64>)>;

/// One captured stereo frame (noise included), and the overview image when frames are written.
pub struct Frame {
    /// The left and right images: whole, or the windows `windows` of them.
    pub left: GrayImage,
    pub right: GrayImage,
    /// The part of each camera's image that `left` and `right` hold, when they are areas of
    /// interest (windows); None for whole images.
    pub windows: Option<[PixelRect; 2]>,
    pub external: Option<RgbaImage>,
    /// The eyes in colour (RGBA, the lens applied, no sensor noise), once
    /// [`Capture::enable_color`] was called.
    pub color: Option<(RgbaImage, RgbaImage)>,
    /// An EMVA sensor of more than 8 bits: its digital numbers (the windows `windows`, like
    /// `left` and `right`, which then hold them scaled to 0..255).
    pub deep: Option<DeepFrame>,
}

/// The digital numbers of a sensor deeper than 8 bits, both eyes.
#[derive(Debug, Clone)]
pub struct DeepFrame {
    pub left: Gray16Image,
    pub right: Gray16Image,
    pub bits: u32,
}

impl Frame {
    /// What auto exposure meters in the left image, DN: the mean over the inner 60 % of the face
    /// whose corners `left` the detector found (the image's held part must contain it), else,
    /// with the whole image held, its 99th percentile; None otherwise.
    pub fn metered_dn(&self, left: &[Option<nalgebra::Point2<f64>>; 4]) -> Option<f64> {
        let (w, h) = self.left.dimensions();
        let rect = self.windows.map(|r| r[0]).unwrap_or(PixelRect::full(w, h));
        let value = |x: u32, y: u32| -> f64 {
            match &self.deep {
                Some(d) => f64::from(d.left.get_pixel(x, y)[0]),
                None => f64::from(self.left.get_pixel(x, y)[0]),
            }
        };
        if let [Some(a), Some(b), Some(c), Some(d)] = left {
            let (mut sum, mut n) = (0.0, 0.0);
            for i in 0..16 {
                for j in 0..16 {
                    let (u, v) = (0.2 + 0.6 * (i as f64 + 0.5) / 16.0, 0.2 + 0.6 * (j as f64 + 0.5) / 16.0);
                    let p = a.coords * ((1.0 - u) * (1.0 - v))
                        + b.coords * (u * (1.0 - v))
                        + c.coords * (u * v)
                        + d.coords * ((1.0 - u) * v);
                    let (x, y) = (p.x.round() - f64::from(rect.x), p.y.round() - f64::from(rect.y));
                    if x < 0.0 || y < 0.0 || x >= f64::from(w) || y >= f64::from(h) {
                        return None;
                    }
                    sum += value(x as u32, y as u32);
                    n += 1.0;
                }
            }
            return Some(sum / n);
        }
        if self.windows.is_some() {
            return None;
        }
        let mut all: Vec<f64> = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| value(x, y)).collect();
        let k = ((all.len() as f64 * 0.99) as usize).min(all.len().saturating_sub(1));
        let (_, p99, _) = all.select_nth_unstable_by(k, f64::total_cmp);
        Some(*p99)
    }
}

impl DeepFrame {
    /// One eye's digital numbers (0 left, 1 right).
    pub fn eye(&self, k: usize) -> crate::vision::Deep<'_> {
        crate::vision::Deep { image: if k == 0 { &self.left } else { &self.right }, bits: self.bits }
    }
}

/// How light becomes gray levels: the lens's fall-off and, for an EMVA sensor, the sensor and
/// the photons per second a white face fully lit sends to a pixel on the axis.
struct Light {
    vignetting: Vignetting,
    sensor: Option<(Sensor, f64)>,
    /// The lens's focus (defocus blur from the depth truth), and JPEG compression.
    focus: Option<crate::camera::lens::Focus>,
    jpeg_quality: Option<u8>,
}

impl Light {
    /// Whether a frame needs the whole images (a blur reaches past any window, and JPEG's
    /// blocks are the whole image's).
    fn whole(&self) -> bool {
        self.focus.is_some() || self.jpeg_quality.is_some()
    }

    /// Defocus of one eye's levels (a whole image of camera `cam` seen from `world_from_camera`
    /// in the scene `rays` casts), from the exact depth of each pixel.
    fn defocus(
        &self,
        levels: &[f32],
        rays: &crate::render::depth::RayScene,
        cam: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
    ) -> Vec<f32> {
        let Some(focus) = self.focus else { return levels.to_vec() };
        let depth = rays.depth_image(cam, world_from_camera);
        crate::camera::lens::defocus(levels, &depth, cam.width as usize, cam.height as usize, |z| {
            focus.radius_px(f64::from(z)) as f32
        })
    }

    /// The image after JPEG compression at the configured quality (itself without one).
    fn jpeg(&self, img: GrayImage) -> Result<GrayImage, SimError> {
        let Some(quality) = self.jpeg_quality else { return Ok(img) };
        let mut bytes = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
            .encode_image(&img)
            .map_err(|e| SimError::Invalid(format!("JPEG compression: {e}")))?;
        let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
            .map_err(|e| SimError::Invalid(format!("JPEG decompression: {e}")))?;
        Ok(decoded.to_luma8())
    }
}

/// The exact projections of a face's corners: what the vision is measured against, each where
/// it was when its camera saw it (the middle of the exposure of the row it lies on; the step's
/// time for an instantaneous camera).
#[derive(Debug, Clone)]
pub struct Exact {
    /// Pixels inside each image (None outside it or behind the camera).
    pub truth: Truth,
    /// The same as log.csv writes them (NaN where missing).
    pub px: CornerPixels,
    /// Depths in the true rig frame (at the time the left camera saw the corner).
    pub depth: [f64; POINTS],
    /// When and from where each camera (left, right) saw each corner.
    pub seen: [[Seen; POINTS]; 2],
}

impl Exact {
    fn set(&mut self, cam: usize, i: usize, px: nalgebra::Point2<f64>) {
        if cam == 0 {
            self.truth.left[i] = Some(px);
        } else {
            self.truth.right[i] = Some(px);
        }
        self.px[i][2 * cam] = px.x;
        self.px[i][2 * cam + 1] = px.y;
    }
}

/// When a camera saw a corner, the camera's optical frame then and the face's object then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    pub t: f64,
    pub world_from_camera: Isometry3<f64>,
    pub world_from_target: Isometry3<f64>,
}

/// The true rig and the face's object at an instant.
pub type PosesAt<'a> = &'a dyn Fn(f64) -> (Isometry3<f64>, Isometry3<f64>);

/// How the frames of a timed camera (an exposure or a rolling shutter) were made.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SubFrameStats {
    /// Frames made of sub-frames, the sub-frames rendered for them, and the most one took.
    pub frames: u64,
    pub subframes: u64,
    pub most: u64,
    /// Frames whose sub-frames the bound (`camera.max_subframes`) cut: their blur is coarser
    /// than 0.5 px (0.25 px within a rolling shutter's band).
    pub cut: u64,
    /// The fastest image motion a frame was split for, px/s.
    pub fastest_px_s: f64,
    /// The exposures of the frames: the shortest, their sum and the longest, s.
    pub exposure_min_s: f64,
    pub exposure_sum_s: f64,
    pub exposure_max_s: f64,
}

/// The renderer a run draws with: lent by its caller (one renderer serves run after run),
/// owned by the run (a simulator that lives on its own, as the Python package's does), or
/// shared with other runs stepped in lock-step (a batch, see [`Renderer::set_batching`]).
pub enum RendererRef<'r> {
    Lent(&'r mut Renderer),
    Owned(Box<Renderer>),
    Shared(std::sync::Arc<std::sync::Mutex<Renderer>>),
}

/// The renderer while a run uses it.
pub enum RendererMut<'a> {
    Direct(&'a mut Renderer),
    Locked(std::sync::MutexGuard<'a, Renderer>),
}

impl std::ops::Deref for RendererMut<'_> {
    type Target = Renderer;
    fn deref(&self) -> &Renderer {
        match self {
            RendererMut::Direct(r) => r,
            RendererMut::Locked(r) => r,
        }
    }
}

impl std::ops::DerefMut for RendererMut<'_> {
    fn deref_mut(&mut self) -> &mut Renderer {
        match self {
            RendererMut::Direct(r) => r,
            RendererMut::Locked(r) => r,
        }
    }
}

impl RendererRef<'_> {
    /// The renderer, for one use (a shared one locked meanwhile; one that a panic left locked
    /// is still a renderer: its state is rebuilt by every submission).
    pub fn get(&mut self) -> RendererMut<'_> {
        match self {
            RendererRef::Lent(r) => RendererMut::Direct(r),
            RendererRef::Owned(r) => RendererMut::Direct(r),
            RendererRef::Shared(r) => RendererMut::Locked(r.lock().unwrap_or_else(|e| e.into_inner())),
        }
    }
}

/// Rendering, lens, noise and render-ahead for one run.
pub struct Capture<'r> {
    renderer: Option<RendererRef<'r>>,
    views: Option<Views>,
    /// With a distorted lens: the pinhole camera the views render with, and the remap to the lens.
    lens: Option<(Intrinsics, Remap)>,
    noise: PixelNoise,
    light: Light,
    true_rig: StereoRig,
    /// The true cameras in the modelled rig frame (the hand–eye error).
    model_rig_from_true_rig: Isometry3<f64>,
    /// The next frame, submitted before this frame's vision and control ran, with the scene and
    /// views it was rendered from: used only if the next frame's scene and views equal them.
    speculative: Option<Speculative>,
    render_ahead: bool,
    /// Render only the areas the feature source reads, when it says which.
    areas_of_interest: bool,
    /// The areas asked for in the last frame, to foresee the next frame's.
    last_asked: Option<[PixelRect; 2]>,
    pub stats: CaptureStats,
    pub timed: SubFrameStats,
}

/// A frame submitted ahead: its scene, views and windows (None: whole images).
struct Speculative {
    scene: Scene,
    list: ViewList,
    windows: Option<[PixelRect; 2]>,
    submission: Submission,
}

/// How the frames of a run were captured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CaptureStats {
    /// Frames captured.
    pub frames: u64,
    /// Frames captured as areas of interest (windows) rather than whole images.
    pub windowed: u64,
    /// Frames whose render ahead was used (it had foreseen the scene, the poses and, for a
    /// window, the area asked for).
    pub foreseen: u64,
    /// Pixels rendered per camera, summed over the frames.
    pub pixels: u64,
}

/// A frame made of sub-frames: when each row was exposed, and the scene and the modelled rig at
/// each sub-frame's instant.
pub struct TimedFrame<'a> {
    pub subframes: &'a SubFrames,
    pub instants: Vec<(Scene, Isometry3<f64>)>,
    /// The fastest image motion the sub-frames were counted for, px/s.
    pub speed_px_s: f64,
    /// Each row's exposure, s (what an EMVA sensor integrates its light over).
    pub exposure_s: f64,
}

/// Pixels added on every side of a foreseen area of interest, beyond the motion foreseen.
const FORESIGHT_PAD_PX: i64 = 4;

impl<'r> Capture<'r> {
    /// `renderer` is needed when `images` (the feature source reads pixels) or `external_view`.
    pub fn new(
        sc: &Scenario,
        true_rig: StereoRig,
        model_rig_from_true_rig: Isometry3<f64>,
        renderer: Option<RendererRef<'r>>,
        images: bool,
        external_view: bool,
    ) -> Result<Capture<'r>, SimError> {
        let true_cam = sc.camera.intrinsics();
        let lens = (!true_cam.distortion.is_zero()).then(|| Remap::distorting(&true_cam));
        let mut renderer = renderer;
        let views = match (renderer.as_mut().map(|r| r.get()), images || external_view) {
            (Some(mut r), true) => {
                // A distorted lens: render a pinhole image large enough, then remap it.
                let render_cam = match &lens {
                    Some((pinhole, _)) => *pinhole,
                    None => true_cam,
                };
                // An EMVA sensor reads light unrounded (linear 16-bit floats).
                let format = match sc.camera.sensor.model {
                    SensorModel::Gaussian => PixelFormat::Gray,
                    SensorModel::Emva => PixelFormat::GrayLinear,
                };
                let cfg = RenderConfig::new(render_cam, format, sc.camera.samples);
                let [left, right] = r.add_stereo_views(cfg)?;
                let external = if external_view {
                    Some(r.add_view(RenderConfig::new(Intrinsics::default(), PixelFormat::Rgba, 4))?)
                } else {
                    None
                };
                Some(Views { left, right, external, color: None, eye: cfg })
            }
            (None, true) => return Err(SimError::Invalid("rendered features need a renderer".into())),
            _ => None,
        };
        let noise = PixelNoise::new(sc.camera.noise_sigma, sc.seed ^ 0x5eed)?;
        let c = &sc.camera;
        let sensor = match c.sensor.model {
            SensorModel::Gaussian => None,
            SensorModel::Emva => {
                let mut s = Sensor::new(c.sensor.clone(), sc.seed ^ 0xe3a1_1288)
                    .map_err(|e| SimError::Invalid(e.within("camera.sensor").to_string()))?;
                s.prepare(c.width as usize, c.height as usize);
                let rate = crate::camera::lens::photons_per_s(sc.scene.illuminance_lux, c.f_number, c.pixel_pitch_um);
                Some((s, rate))
            }
        };
        let light = Light { vignetting: c.vignetting.clone(), sensor, focus: c.focus(), jpeg_quality: c.jpeg_quality };
        Ok(Capture {
            renderer,
            views,
            lens,
            noise,
            light,
            true_rig,
            model_rig_from_true_rig,
            speculative: None,
            render_ahead: true,
            areas_of_interest: true,
            last_asked: None,
            stats: CaptureStats::default(),
            timed: SubFrameStats::default(),
        })
    }

    /// The adapter's name, or what stands in for one.
    pub fn renderer_name(&self) -> String {
        match &self.renderer {
            Some(RendererRef::Lent(r)) => r.adapter(),
            Some(RendererRef::Owned(r)) => r.adapter(),
            Some(RendererRef::Shared(r)) => r.lock().unwrap_or_else(|e| e.into_inner()).adapter(),
            None => "none (ideal features)".into(),
        }
    }

    /// Whether frames are rendered (a renderer and views to render).
    pub fn renders(&self) -> bool {
        self.views.is_some()
    }

    /// From now on every frame also renders the two eyes in colour ([`Frame::color`]). An error
    /// without rendered views (the ideal feature source and no overview).
    pub fn enable_color(&mut self) -> Result<(), SimError> {
        let (Some(mut r), Some(v)) = (self.renderer.as_mut().map(|r| r.get()), self.views.as_mut()) else {
            return Err(SimError::Invalid(
                "colour images need rendered frames: a renderer, and vision.source = \"pixels\"".into(),
            ));
        };
        if v.color.is_none() {
            let cfg = RenderConfig { format: PixelFormat::Rgba, ..v.eye };
            let [left, right] = r.add_stereo_views(cfg)?;
            v.color = Some((left, right));
        }
        Ok(())
    }

    /// Whether frames carry colour images of the eyes.
    pub fn color_enabled(&self) -> bool {
        self.views.as_ref().is_some_and(|v| v.color.is_some())
    }

    pub fn set_render_ahead(&mut self, on: bool) {
        self.render_ahead = on;
    }

    /// Whether frames render only the areas of interest that the feature source asks for (on
    /// by default); off, every frame renders the whole images.
    pub fn set_areas_of_interest(&mut self, on: bool) {
        self.areas_of_interest = on;
    }

    /// Whether a frame rendered ahead would be used (render-ahead on, and views to render).
    pub fn renders_ahead(&self) -> bool {
        self.render_ahead && self.views.is_some()
    }

    /// The true cameras with the rig at `world_from_rig`.
    pub fn world_from_true_rig(&self, world_from_model_rig: &Isometry3<f64>) -> Isometry3<f64> {
        world_from_model_rig * self.model_rig_from_true_rig
    }

    /// The exact projections at time `t` of the features (`corners`, in its frame) of the object
    /// at `world_from_object`, the true rig at `world_from_true_rig`: every corner seen at `t`.
    pub fn exact(
        &self,
        t: f64,
        world_from_true_rig: &Isometry3<f64>,
        world_from_object: &Isometry3<f64>,
        corners: &[Point3<f64>; POINTS],
    ) -> Exact {
        let rig_from_object = world_from_true_rig.inverse() * world_from_object;
        let cameras =
            [world_from_true_rig * self.true_rig.rig_from_left(), world_from_true_rig * self.true_rig.rig_from_right()];
        let seen = cameras
            .map(|world_from_camera| [Seen { t, world_from_camera, world_from_target: *world_from_object }; POINTS]);
        let mut out = Exact { truth: Truth::default(), px: [[f64::NAN; 4]; POINTS], depth: [0.0; POINTS], seen };
        for (i, s) in sight(&self.true_rig, &rig_from_object, corners).iter().enumerate() {
            out.depth[i] = s.depth;
            for cam in 0..2 {
                if let Some(px) = s.in_view(&self.true_rig, cam, 0.0) {
                    out.set(cam, i, px);
                }
            }
        }
        out
    }

    /// The exact projections of a timed camera's frame read out at `t_end`: each corner where it
    /// was at the middle of the exposure of the row it lies on (`poses_at`: the true rig and
    /// the face's object at an instant). The row and the time are found together: from the
    /// middle row, a few fixed-point steps (a row's time moves by the line time per row, so
    /// each step shrinks the time's error by the image motion's share of a row per line time).
    pub fn exact_timed(
        &self,
        timing: &Timing,
        t_end: f64,
        poses_at: PosesAt,
        corners: &[Point3<f64>; POINTS],
    ) -> Exact {
        let (rig0, object0) = poses_at(timing.seen_at(0.5 * timing.height as f64, t_end));
        let mut out = self.exact(t_end, &rig0, &object0, corners);
        out.truth = Truth::default();
        out.px = [[f64::NAN; 4]; POINTS];
        for cam in 0..2 {
            for (i, corner) in corners.iter().enumerate() {
                let mut row = 0.5 * timing.height as f64;
                let mut seen = None;
                for _ in 0..6 {
                    let t = timing.seen_at(row, t_end);
                    let (world_from_true_rig, world_from_target) = poses_at(t);
                    let rig_from_object = world_from_true_rig.inverse() * world_from_target;
                    let s = sight(&self.true_rig, &rig_from_object, &[*corner; POINTS])[0];
                    let world_from_camera = world_from_true_rig * self.true_rig.rig_from(cam);
                    seen = Some((s, Seen { t, world_from_camera, world_from_target }));
                    match s.px[cam] {
                        Some(px) if px.y.is_finite() => row = px.y,
                        _ => break,
                    }
                }
                let Some((s, at)) = seen else { continue };
                out.seen[cam][i] = at;
                if cam == 0 {
                    out.depth[i] = s.depth;
                }
                if let Some(px) = s.in_view(&self.true_rig, cam, 0.0) {
                    out.set(cam, i, px);
                }
            }
        }
        out
    }

    /// The fastest image motion of the cube's corners (top and bottom) over `times`, with the
    /// true rig and the cube at each (`poses_at`), px/s, between two instants at which a corner
    /// is in the image: what a frame's sub-frames are split by.
    pub fn image_speed(&self, times: &[f64], poses_at: PosesAt, size: f64) -> f64 {
        let top = super::world::face_corners(size);
        let mut bottom = top;
        for c in bottom.iter_mut() {
            c.z -= size;
        }
        let project = |t: f64| {
            let (rig, object) = poses_at(t);
            let rig_from_object = rig.inverse() * object;
            let (a, b) =
                (sight(&self.true_rig, &rig_from_object, &top), sight(&self.true_rig, &rig_from_object, &bottom));
            a.iter()
                .chain(b.iter())
                .flat_map(|s| [s.in_view(&self.true_rig, 0, 0.0), s.in_view(&self.true_rig, 1, 0.0)])
                .collect::<Vec<_>>()
        };
        let mut fastest: f64 = 0.0;
        let mut last: Option<(f64, Vec<Option<nalgebra::Point2<f64>>>)> = None;
        for &t in times {
            let now = project(t);
            if let Some((t0, before)) = &last {
                let dt = t - t0;
                if dt > 0.0 {
                    for (a, b) in before.iter().zip(&now) {
                        if let (Some(a), Some(b)) = (a, b) {
                            fastest = fastest.max((b - a).norm() / dt);
                        }
                    }
                }
            }
            last = Some((t, now));
        }
        fastest
    }

    /// Renders frame `frame_index` (the control step: it keys the sensor noise) of `scene` with
    /// the rig at `world_from_rig` (the frame submitted ahead, when it was
    /// foreseen right) and submits `next`, the next frame's scene and rig, to render while this
    /// one is searched. `asked`: the areas of interest the feature source will read (rendered
    /// alone when both are given, areas of interest are on, and neither a lens remap, colour
    /// nor the overview needs the whole images). None when there is nothing to render with
    /// (the ideal feature source).
    pub fn frame(
        &mut self,
        frame_index: u64,
        scene: Scene,
        world_from_rig: &Isometry3<f64>,
        next: Option<(Scene, Isometry3<f64>)>,
        with_external: bool,
        asked: [Option<PixelRect>; 2],
    ) -> Result<Option<Frame>, SimError> {
        let (Some(mut guard), Some(v)) = (self.renderer.as_mut().map(|r| r.get()), &self.views) else {
            return Ok(None);
        };
        let r: &mut Renderer = &mut guard;
        let windows =
            alone(asked, self.areas_of_interest && !needs_whole(self.lens.is_some(), v, with_external, &self.light));
        let list = view_list(v, &self.true_rig, &(world_from_rig * self.model_rig_from_true_rig), with_external);
        let next = next.map(|(s, rig)| {
            let l = view_list(v, &self.true_rig, &(rig * self.model_rig_from_true_rig), with_external);
            (s, l)
        });
        // This frame: the one submitted at the last step if it was foreseen right (a whole
        // frame serves any window).
        let submit = |r: &mut Renderer, scene: &Scene, list: &ViewList, windows: Option<[PixelRect; 2]>| match windows {
            Some([a, b]) => {
                let mut w = vec![None; list.len()];
                w[0] = Some(a);
                w[1] = Some(b);
                r.submit_windows(scene, list, &w).map_err(SimError::from)
            }
            None => Ok(r.submit(scene, list)),
        };
        let covers = |had: &Option<[PixelRect; 2]>| match (had, &windows) {
            (None, _) => true,
            (Some(_), None) => false,
            (Some(h), Some(w)) => h[0].contains(&w[0]) && h[1].contains(&w[1]),
        };
        let (submission, rendered) = match self.speculative.take() {
            Some(sp) if sp.scene == scene && sp.list == list && covers(&sp.windows) => {
                self.stats.foreseen += 1;
                (sp.submission, sp.windows)
            }
            Some(stale) => {
                r.collect(stale.submission)?;
                (submit(r, &scene, &list, windows)?, windows)
            }
            None => (submit(r, &scene, &list, windows)?, windows),
        };
        r.collect(submission)?;
        // The next frame renders while this one's pixels are searched, its windows foreseen
        // from this frame's and the last one's. (Kept at once: a submission must be collected,
        // here or when the capture is dropped.)
        let foreseen = windows.map(|w| {
            let (width, height) = (self.true_rig.left.width, self.true_rig.left.height);
            [0, 1].map(|k| foresee(&w[k], self.last_asked.map(|l| l[k]).as_ref(), width, height))
        });
        self.last_asked = windows;
        self.speculative = match next {
            Some((s, l)) => {
                let submission = submit(r, &s, &l, foreseen)?;
                Some(Speculative { scene: s, list: l, windows: foreseen, submission })
            }
            None => None,
        };
        let (mut left, mut right) = match &self.lens {
            Some((_, remap)) => {
                let c = &self.true_rig.left;
                let mut l = GrayImage::new(c.width, c.height);
                let mut rr = GrayImage::new(c.width, c.height);
                remap.apply(r.pixels(v.left), &mut l);
                remap.apply(r.pixels(v.right), &mut rr);
                (l, rr)
            }
            None => (r.gray_image(v.left), r.gray_image(v.right)),
        };
        let rects = rendered.unwrap_or([PixelRect::full(left.width(), left.height()); 2]);
        if self.light.focus.is_some() {
            let rays = crate::render::depth::RayScene::new(&scene);
            for (k, img) in [&mut left, &mut right].into_iter().enumerate() {
                let levels: Vec<f32> = img.iter().map(|&p| f32::from(p)).collect();
                let blurred = self.light.defocus(&levels, &rays, self.true_rig.camera(k), &list[k].1);
                for (p, b) in img.iter_mut().zip(blurred) {
                    *p = (b + 0.5).floor().clamp(0.0, 255.0) as u8;
                }
            }
        }
        vignette_and_noise(&self.light, &self.noise, &self.true_rig, [&mut left, &mut right], &rects, frame_index);
        let (left, right) = (self.light.jpeg(left)?, self.light.jpeg(right)?);
        self.stats.frames += 1;
        self.stats.windowed += rendered.is_some() as u64;
        self.stats.pixels += rects[0].area();
        let external = v.external.filter(|_| with_external).map(|e| r.rgba_image(e));
        let color = v.color.map(|(l, rr)| {
            let eye = |id: ViewId| match &self.lens {
                Some((_, remap)) => {
                    let c = &self.true_rig.left;
                    remap_rgba(remap, r.pixels(id), c.width, c.height)
                }
                None => r.rgba_image(id),
            };
            (eye(l), eye(rr))
        });
        Ok(Some(Frame { left, right, windows: rendered, external, color, deep: None }))
    }
}

impl Capture<'_> {
    /// Renders frame `frame_index` of a timed camera from its sub-frames: each row of each
    /// image is the mean, in linear light (the gray levels are linear: an R8 target without a
    /// transfer curve), of the sub-frames over its row's exposure, each sub-frame rendering only
    /// the rows it has a weight in (within the areas `asked`, as [`Capture::frame`] chooses
    /// them). The lens remap applies to each sub-frame, the sensor noise to the mean; colour
    /// eyes are averaged the same way, and the overview is the last sub-frame's.
    pub fn frame_timed(
        &mut self,
        frame_index: u64,
        timed: TimedFrame,
        with_external: bool,
        asked: [Option<PixelRect>; 2],
    ) -> Result<Option<Frame>, SimError> {
        let (Some(mut guard), Some(v)) = (self.renderer.as_mut().map(|r| r.get()), &self.views) else {
            return Ok(None);
        };
        let r: &mut Renderer = &mut guard;
        if let Some(stale) = self.speculative.take() {
            r.collect(stale.submission)?;
        }
        let (width, height) = (self.true_rig.left.width, self.true_rig.left.height);
        let windows =
            alone(asked, self.areas_of_interest && !needs_whole(self.lens.is_some(), v, with_external, &self.light));
        let rects = windows.unwrap_or([PixelRect::full(width, height); 2]);
        let sub = timed.subframes;
        // The eyes (gray left, right; then colour left, right), each with its channels and the
        // sensor rectangle it holds.
        let mut eyes: Vec<(ViewId, usize, PixelRect)> = vec![(v.left, 1, rects[0]), (v.right, 1, rects[1])];
        if let Some((l, rr)) = v.color {
            eyes.extend([(l, 4, rects[0]), (rr, 4, rects[1])]);
        }
        let mut sums: Vec<Vec<f32>> = eyes.iter().map(|(_, ch, rect)| vec![0.0; ch * rect.area() as usize]).collect();
        let mut row_weight = vec![0f32; height as usize];
        let (mut pinhole, mut pinhole_levels) = (Vec::new(), Vec::new());
        let mut levels: Vec<f32>;
        for (j, (scene, world_from_rig)) in timed.instants.iter().enumerate() {
            let (first, end) = sub.rows(j);
            if first >= end {
                continue;
            }
            for (row, w) in row_weight.iter_mut().enumerate().take(end as usize).skip(first as usize) {
                *w = sub.weight(j, row as u32) as f32;
            }
            let list = view_list(v, &self.true_rig, &(world_from_rig * self.model_rig_from_true_rig), false);
            // Only the rows this sub-frame weighs in, within each eye's rectangle (a lens
            // remap needs the whole pinhole image).
            let bands: Vec<Option<PixelRect>> = eyes
                .iter()
                .map(|(_, _, rect)| {
                    let (y0, y1) = (first.max(rect.y), end.min(rect.bottom()));
                    (y0 < y1).then(|| PixelRect::new(rect.x, y0, rect.width, y1 - y0))
                })
                .collect();
            if self.lens.is_none() && bands.iter().all(Option::is_none) {
                continue;
            }
            let submission = if self.lens.is_some() {
                r.submit(scene, &list)
            } else {
                // An eye with no row in this sub-frame renders a one-pixel window, unread.
                let w: Vec<Option<PixelRect>> =
                    bands.iter().map(|b| Some(b.unwrap_or(PixelRect::new(0, 0, 1, 1)))).collect();
                r.submit_windows(scene, &list, &w)?
            };
            r.collect(submission)?;
            for (k, ((id, ch, rect), sum)) in eyes.iter().zip(sums.iter_mut()).enumerate() {
                let Some(band) = (if self.lens.is_some() { Some(*rect) } else { bands[k] }) else { continue };
                let linear = r.view_config(*id).format == PixelFormat::GrayLinear;
                // The sub-frame's pixels of this eye, as (sensor rectangle, samples): bytes, or
                // levels in linear light on the 0..255 scale.
                let (got, samples) = match (&self.lens, linear) {
                    (Some((_, remap)), true) => {
                        pinhole_levels.resize((width * height) as usize, 0.0);
                        remap.apply_levels(&r.linear_levels(*id), &mut pinhole_levels);
                        (PixelRect::full(width, height), Samples::Levels(&pinhole_levels[..]))
                    }
                    (Some((_, remap)), false) => {
                        pinhole.resize(ch * (width * height) as usize, 0);
                        if *ch == 1 {
                            remap.apply(r.pixels(*id), &mut pinhole);
                        } else {
                            pinhole.copy_from_slice(remap_rgba(remap, r.pixels(*id), width, height).as_raw());
                        }
                        (PixelRect::full(width, height), Samples::Bytes(&pinhole[..]))
                    }
                    (None, true) => {
                        levels = r.linear_levels(*id);
                        (r.pixels_window(*id), Samples::Levels(&levels[..]))
                    }
                    (None, false) => (r.pixels_window(*id), Samples::Bytes(r.pixels(*id))),
                };
                let (y0, y1) = (band.y.max(first), band.bottom().min(end));
                for y in y0..y1 {
                    let w = row_weight[y as usize];
                    let src = ((y - got.y) * got.width + (rect.x - got.x)) as usize * ch;
                    let dst = ((y - rect.y) * rect.width) as usize * ch;
                    let n = rect.width as usize * ch;
                    let out = &mut sum[dst..dst + n];
                    match samples {
                        Samples::Bytes(b) => {
                            for (a, &b) in out.iter_mut().zip(&b[src..src + n]) {
                                *a += w * f32::from(b);
                            }
                        }
                        Samples::Levels(l) => {
                            for (a, &l) in out.iter_mut().zip(&l[src..src + n]) {
                                *a += w * l;
                            }
                        }
                    }
                }
            }
        }
        let to_bytes =
            |sum: &[f32]| sum.iter().map(|&a| (a + 0.5).floor().clamp(0.0, 255.0) as u8).collect::<Vec<u8>>();
        let gray = |k: usize, bytes: Vec<u8>| -> Result<GrayImage, SimError> {
            let rect = eyes[k].2;
            GrayImage::from_raw(rect.width, rect.height, bytes)
                .ok_or_else(|| SimError::Invalid("a sub-frame sum does not have its image's size".into()))
        };
        // Defocus, from the depth at the middle sub-frame.
        if self.light.focus.is_some() {
            let (scene, world_from_rig) = &timed.instants[timed.instants.len() / 2];
            let list = view_list(v, &self.true_rig, &(world_from_rig * self.model_rig_from_true_rig), false);
            let rays = crate::render::depth::RayScene::new(scene);
            for k in 0..2 {
                sums[k] = self.light.defocus(&sums[k], &rays, self.true_rig.camera(k), &list[k].1);
            }
        }
        let (left, right, deep) = match &self.light.sensor {
            Some((sensor, rate)) => {
                // Photons per pixel over the exposure: the mean level (a white face fully lit is
                // 255) times the flux of white, the lens's fall-off at the pixel.
                let bits = sensor.config().bits;
                let max = f64::from(sensor.config().max_dn());
                let mut dn: Vec<Vec<u16>> = Vec::with_capacity(2);
                for (k, sum) in sums.iter().take(2).enumerate() {
                    let rect = eyes[k].2;
                    let cam = self.true_rig.camera(k);
                    let scale = (rate * timed.exposure_s / 255.0) as f32;
                    let mut photons: Vec<f32> = sum.iter().map(|&a| a * scale).collect();
                    if !self.light.vignetting.is_none() {
                        for (i, p) in photons.iter_mut().enumerate() {
                            let (x, y) = (rect.x + i as u32 % rect.width, rect.y + i as u32 / rect.width);
                            *p *= self.light.vignetting.at(cam, f64::from(x), f64::from(y)) as f32;
                        }
                    }
                    let mut out = vec![0u16; photons.len()];
                    let origin = (rect.x as usize, rect.y as usize);
                    sensor.expose(
                        &photons,
                        rect.width as usize,
                        origin,
                        width as usize,
                        timed.exposure_s,
                        frame_index,
                        k as u32,
                        &mut out,
                    );
                    dn.push(out);
                }
                let to_eight = (255.0 / max) as f32;
                let eight = |d: &[u16]| d.iter().map(|&v| (f32::from(v) * to_eight + 0.5) as u8).collect::<Vec<u8>>();
                let (l, rr) = (gray(0, eight(&dn[0]))?, gray(1, eight(&dn[1]))?);
                let deep = if bits > 8 {
                    let image = |k: usize, d: Vec<u16>| {
                        let rect = eyes[k].2;
                        Gray16Image::from_raw(rect.width, rect.height, d)
                            .ok_or_else(|| SimError::Invalid("a sensor image does not have its image's size".into()))
                    };
                    let mut dn = dn.into_iter();
                    let (a, b) = (dn.next().unwrap_or_default(), dn.next().unwrap_or_default());
                    Some(DeepFrame { left: image(0, a)?, right: image(1, b)?, bits })
                } else {
                    None
                };
                (l, rr, deep)
            }
            None => {
                let (mut left, mut right) = (gray(0, to_bytes(&sums[0]))?, gray(1, to_bytes(&sums[1]))?);
                vignette_and_noise(
                    &self.light,
                    &self.noise,
                    &self.true_rig,
                    [&mut left, &mut right],
                    &rects,
                    frame_index,
                );
                (left, right, None)
            }
        };
        let (left, right) = (self.light.jpeg(left)?, self.light.jpeg(right)?);
        let color = if eyes.len() == 4 {
            let rgba = |k: usize| {
                RgbaImage::from_raw(width, height, to_bytes(&sums[k]))
                    .ok_or_else(|| SimError::Invalid("a sub-frame sum does not have its image's size".into()))
            };
            Some((rgba(2)?, rgba(3)?))
        } else {
            None
        };
        let external = match (v.external, with_external, timed.instants.last()) {
            (Some(e), true, Some((scene, world_from_rig))) => {
                let mut list = view_list(v, &self.true_rig, &(world_from_rig * self.model_rig_from_true_rig), true);
                list.retain(|(id, _)| *id == e);
                r.render(scene, &list)?;
                Some(r.rgba_image(e))
            }
            _ => None,
        };
        let n = sub.len() as u64;
        self.stats.frames += 1;
        self.stats.windowed += windows.is_some() as u64;
        self.stats.pixels += rects[0].area();
        self.timed.frames += 1;
        self.timed.subframes += n;
        self.timed.most = self.timed.most.max(n);
        self.timed.cut += sub.cut as u64;
        self.timed.fastest_px_s = self.timed.fastest_px_s.max(timed.speed_px_s);
        let first = self.timed.frames == 1;
        self.timed.exposure_min_s =
            if first { timed.exposure_s } else { self.timed.exposure_min_s.min(timed.exposure_s) };
        self.timed.exposure_max_s = self.timed.exposure_max_s.max(timed.exposure_s);
        self.timed.exposure_sum_s += timed.exposure_s;
        self.last_asked = windows;
        Ok(Some(Frame { left, right, windows, external, color, deep }))
    }
}

/// The areas of interest to render alone: both asked for, and nothing else needing the whole
/// images (`may`: areas of interest on, and nothing of [`needs_whole`]).
fn alone(asked: [Option<PixelRect>; 2], may: bool) -> Option<[PixelRect; 2]> {
    match asked {
        [Some(l), Some(r)] if may => Some([l, r]),
        _ => None,
    }
}

/// Whether a frame needs the whole images: a lens remap, colour eyes, the overview, defocus or
/// JPEG.
fn needs_whole(lens: bool, v: &Views, with_external: bool, light: &Light) -> bool {
    lens || v.color.is_some() || with_external || light.whole()
}

/// The lens's fall-off, then the Gaussian sensor noise, on both eyes' 8-bit images (each the
/// part `rects` of its camera's image).
fn vignette_and_noise(
    light: &Light,
    noise: &PixelNoise,
    rig: &StereoRig,
    eyes: [&mut GrayImage; 2],
    rects: &[PixelRect; 2],
    frame: u64,
) {
    let [left, right] = eyes;
    if !light.vignetting.is_none() {
        for (k, img) in [&mut *left, &mut *right].into_iter().enumerate() {
            vignette_bytes(&light.vignetting, rig.camera(k), img, &rects[k]);
        }
    }
    add_noise(noise, [left, right], rects, rig.left.width as usize, frame);
}

/// A sub-frame's pixels of one eye: 8-bit bytes, or levels in linear light (0..255 scale).
#[derive(Clone, Copy)]
enum Samples<'a> {
    Bytes(&'a [u8]),
    Levels(&'a [f32]),
}

/// The lens's fall-off on an 8-bit image holding the part `rect` of camera `cam`'s image
/// (each level scaled, rounded half up).
fn vignette_bytes(v: &Vignetting, cam: &Intrinsics, img: &mut GrayImage, rect: &PixelRect) {
    let w = img.width();
    for (i, p) in img.iter_mut().enumerate() {
        let (x, y) = (rect.x + i as u32 % w, rect.y + i as u32 / w);
        *p = (f64::from(*p) * v.at(cam, f64::from(x), f64::from(y)) + 0.5).floor().clamp(0.0, 255.0) as u8;
    }
}

/// The sensor noise on both eyes' images, each the part `rects` of an image `full_width` wide.
fn add_noise(noise: &PixelNoise, eyes: [&mut GrayImage; 2], rects: &[PixelRect; 2], full_width: usize, frame: u64) {
    for (k, img) in eyes.into_iter().enumerate() {
        let (w, rect) = (img.width() as usize, rects[k]);
        noise.apply_window(img, w, (rect.x as usize, rect.y as usize), full_width, frame, k as u32);
    }
}

/// The area of interest to render ahead for the next frame, from this frame's (`now`) and
/// the last one's: each edge where it moved to at the rate it moved, with room for twice that
/// motion and a few pixels more, clipped to the `width × height` image.
fn foresee(now: &PixelRect, last: Option<&PixelRect>, width: u32, height: u32) -> PixelRect {
    let edges = |r: &PixelRect| [r.x as i64, r.y as i64, r.right() as i64, r.bottom() as i64];
    let e = edges(now);
    let d = last.map_or([0; 4], |l| {
        let p = edges(l);
        [e[0] - p[0], e[1] - p[1], e[2] - p[2], e[3] - p[3]]
    });
    let lo = |k: usize| e[k] + (2 * d[k]).min(0) - FORESIGHT_PAD_PX;
    let hi = |k: usize| e[k] + (2 * d[k]).max(0) + FORESIGHT_PAD_PX;
    let x0 = lo(0).clamp(0, width as i64 - 1);
    let y0 = lo(1).clamp(0, height as i64 - 1);
    let x1 = hi(2).clamp(x0 + 1, width as i64);
    let y1 = hi(3).clamp(y0 + 1, height as i64);
    PixelRect::new(x0 as u32, y0 as u32, (x1 - x0) as u32, (y1 - y0) as u32)
}

/// An RGBA pinhole image through the lens remap, channel by channel.
#[expect(clippy::expect_used, reason = "the buffer is made width × height × 4 bytes above")]
fn remap_rgba(remap: &Remap, src: &[u8], width: u32, height: u32) -> RgbaImage {
    let n = (width * height) as usize;
    let mut out = vec![0u8; 4 * n];
    let mut plane_out = vec![0u8; n];
    for ch in 0..4 {
        let plane: Vec<u8> = src.iter().skip(ch).step_by(4).copied().collect();
        remap.apply(&plane, &mut plane_out);
        for (o, &p) in out.iter_mut().skip(ch).step_by(4).zip(&plane_out) {
            *o = p;
        }
    }
    RgbaImage::from_raw(width, height, out).expect("sized")
}

/// The views to render with the true rig at `world_from_true_rig`.
fn view_list(v: &Views, rig: &StereoRig, world_from_true_rig: &Isometry3<f64>, with_external: bool) -> ViewList {
    let mut list = vec![
        (v.left, world_from_true_rig * rig.rig_from_left()),
        (v.right, world_from_true_rig * rig.rig_from_right()),
    ];
    if let Some((l, r)) = v.color {
        list.extend([(l, world_from_true_rig * rig.rig_from_left()), (r, world_from_true_rig * rig.rig_from_right())]);
    }
    if let (Some(e), true) = (v.external, with_external) {
        let overview =
            super::world::look_at(&Point3::new(1.25, -1.0, 0.95), &Point3::new(0.3, 0.0, 0.2), &Vector3::z());
        list.push((e, overview));
    }
    list
}

impl Capture<'_> {
    /// Gives the views back and returns the renderer, if the capture owned it.
    pub fn into_owned_renderer(mut self) -> Option<Renderer> {
        self.release();
        match self.renderer.take() {
            Some(RendererRef::Owned(r)) => Some(*r),
            _ => None,
        }
    }

    fn release(&mut self) {
        if let (Some(mut r), Some(v)) = (self.renderer.as_mut().map(|r| r.get()), self.views.take()) {
            // A frame foreseen for a step that never came: read it back, freeing its buffers.
            if let Some(sp) = self.speculative.take() {
                let _ = r.collect(sp.submission);
            }
            let color = v.color.map_or([None, None], |(l, r)| [Some(l), Some(r)]);
            for id in [Some(v.left), Some(v.right), v.external].into_iter().chain(color).flatten() {
                r.release_view(id);
            }
        }
    }
}

impl Drop for Capture<'_> {
    /// Gives the views back to the renderer, which reuses them for the next run.
    fn drop(&mut self) {
        self.release();
    }
}
