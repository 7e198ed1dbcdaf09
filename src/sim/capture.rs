//! The cameras as the step sees them: rendering, the lens, sensor noise and the frame rendered
//! ahead, behind one type that hands the step two gray images and the exact projections.

use image::{GrayImage, RgbaImage};
use nalgebra::{Isometry3, Point3, Vector3};

use super::plan::{sight, CornerPixels};
use super::run::SimError;
use super::scenario::Scenario;
use crate::camera::{remap::Remap, Intrinsics, StereoRig};
use crate::render::{sensor::PixelNoise, PixelFormat, RenderConfig, Renderer, Scene, Submission, ViewId};
use crate::servo::POINTS;
use crate::vision::Truth;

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
    pub left: GrayImage,
    pub right: GrayImage,
    pub external: Option<RgbaImage>,
    /// The eyes in colour (RGBA, the lens applied, no sensor noise), once
    /// [`Capture::enable_color`] was called.
    pub color: Option<(RgbaImage, RgbaImage)>,
}

/// The exact projections of a face's corners: what the vision is measured against.
#[derive(Debug, Clone)]
pub struct Exact {
    /// Pixels inside each image (None outside it or behind the camera).
    pub truth: Truth,
    /// The same as log.csv writes them (NaN where missing).
    pub px: CornerPixels,
    /// Depths in the true rig frame.
    pub depth: [f64; POINTS],
}

/// The renderer a run draws with: lent by its caller (one renderer serves run after run), or
/// owned by the run (a simulator that lives on its own, as the Python package's does).
pub enum RendererRef<'r> {
    Lent(&'r mut Renderer),
    Owned(Box<Renderer>),
}

impl std::ops::Deref for RendererRef<'_> {
    type Target = Renderer;
    fn deref(&self) -> &Renderer {
        match self {
            RendererRef::Lent(r) => r,
            RendererRef::Owned(r) => r,
        }
    }
}

impl std::ops::DerefMut for RendererRef<'_> {
    fn deref_mut(&mut self) -> &mut Renderer {
        match self {
            RendererRef::Lent(r) => r,
            RendererRef::Owned(r) => r,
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
    true_rig: StereoRig,
    /// The true cameras in the modelled rig frame (the hand–eye error).
    mount: Isometry3<f64>,
    /// The next frame, submitted before this frame's vision and control ran, with the scene and
    /// views it was rendered from: used only if the next frame's scene and views equal them.
    speculative: Option<(Scene, ViewList, Submission)>,
    render_ahead: bool,
}

impl<'r> Capture<'r> {
    /// `renderer` is needed when `images` (the feature source reads pixels) or `external_view`.
    pub fn new(
        sc: &Scenario,
        true_rig: StereoRig,
        mount: Isometry3<f64>,
        renderer: Option<RendererRef<'r>>,
        images: bool,
        external_view: bool,
    ) -> Result<Capture<'r>, SimError> {
        let true_cam = sc.camera.intrinsics();
        let lens = (!true_cam.distortion.is_zero()).then(|| Remap::distorting(&true_cam));
        let mut renderer = renderer;
        let views = match (&mut renderer, images || external_view) {
            (Some(r), true) => {
                // A distorted lens: render a pinhole image large enough, then remap it.
                let render_cam = match &lens {
                    Some((pinhole, _)) => *pinhole,
                    None => true_cam,
                };
                let cfg = RenderConfig::new(render_cam, PixelFormat::Gray, sc.camera.samples);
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
        let noise = PixelNoise::new(sc.camera.noise_sigma, sc.seed ^ 0x5eed).map_err(SimError::Invalid)?;
        Ok(Capture { renderer, views, lens, noise, true_rig, mount, speculative: None, render_ahead: true })
    }

    /// The adapter's name, or what stands in for one.
    pub fn renderer_name(&self) -> String {
        self.renderer.as_ref().map(|r| r.adapter()).unwrap_or_else(|| "none (ideal features)".into())
    }

    /// Whether frames are rendered (a renderer and views to render).
    pub fn renders(&self) -> bool {
        self.views.is_some()
    }

    /// From now on every frame also renders the two eyes in colour ([`Frame::color`]). An error
    /// without rendered views (the ideal feature source and no overview).
    pub fn enable_color(&mut self) -> Result<(), SimError> {
        let (Some(r), Some(v)) = (self.renderer.as_deref_mut(), self.views.as_mut()) else {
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

    /// Whether a frame rendered ahead would be used (render-ahead on, and views to render).
    pub fn renders_ahead(&self) -> bool {
        self.render_ahead && self.views.is_some()
    }

    /// The true cameras with the rig at `world_from_rig`.
    pub fn world_from_cameras(&self, world_from_rig: &Isometry3<f64>) -> Isometry3<f64> {
        world_from_rig * self.mount
    }

    /// The exact projections of the top face (edge `size`) of the object at `world_from_object`.
    pub fn exact(&self, world_from_cameras: &Isometry3<f64>, world_from_object: &Isometry3<f64>, size: f64) -> Exact {
        let rig_from_object = world_from_cameras.inverse() * world_from_object;
        let mut out = Exact { truth: Truth::default(), px: [[f64::NAN; 4]; POINTS], depth: [0.0; POINTS] };
        for (i, s) in sight(&self.true_rig, &rig_from_object, &super::world::face_corners(size)).iter().enumerate() {
            out.depth[i] = s.depth;
            for cam in 0..2 {
                if let Some(px) = s.in_view(&self.true_rig, cam, 0.0) {
                    if cam == 0 {
                        out.truth.left[i] = Some(px);
                    } else {
                        out.truth.right[i] = Some(px);
                    }
                    out.px[i][2 * cam] = px.x;
                    out.px[i][2 * cam + 1] = px.y;
                }
            }
        }
        out
    }

    /// Renders frame `frame_index` (the control step: it keys the sensor noise) of `scene` with
    /// the rig at `world_from_rig` (the frame submitted ahead, when it was
    /// foreseen right) and submits `next`, the next frame's scene and rig, to render while this
    /// one is searched. None when there is nothing to render with (the ideal feature source).
    pub fn frame(
        &mut self,
        frame_index: u64,
        scene: Scene,
        world_from_rig: &Isometry3<f64>,
        next: Option<(Scene, Isometry3<f64>)>,
        with_external: bool,
    ) -> Result<Option<Frame>, SimError> {
        let (Some(r), Some(v)) = (self.renderer.as_deref_mut(), &self.views) else {
            return Ok(None);
        };
        let list = view_list(v, &self.true_rig, &(world_from_rig * self.mount), with_external);
        let next = next.map(|(s, rig)| {
            let l = view_list(v, &self.true_rig, &(rig * self.mount), with_external);
            (s, l)
        });
        // This frame: the one submitted at the last step if it was foreseen right.
        let submission = match self.speculative.take() {
            Some((s, l, sub)) if s == scene && l == list => sub,
            Some((_, _, stale)) => {
                r.collect(stale)?;
                r.submit(&scene, &list)
            }
            None => r.submit(&scene, &list),
        };
        r.collect(submission)?;
        // The next frame renders while this one's pixels are searched. (Kept at once: a
        // submission must be collected, here or when the capture is dropped.)
        self.speculative = next.map(|(s, l)| {
            let sub = r.submit(&s, &l);
            (s, l, sub)
        });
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
        let width = left.width() as usize;
        self.noise.apply(&mut left, width, frame_index, 0);
        self.noise.apply(&mut right, width, frame_index, 1);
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
        Ok(Some(Frame { left, right, external, color }))
    }
}

/// An RGBA pinhole image through the lens remap, channel by channel.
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

/// The views to render with the true cameras at `world_from_cameras`.
fn view_list(v: &Views, rig: &StereoRig, world_from_cameras: &Isometry3<f64>, with_external: bool) -> ViewList {
    let mut list =
        vec![(v.left, world_from_cameras * rig.rig_from_left()), (v.right, world_from_cameras * rig.rig_from_right())];
    if let Some((l, r)) = v.color {
        list.extend([(l, world_from_cameras * rig.rig_from_left()), (r, world_from_cameras * rig.rig_from_right())]);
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
        if let (Some(r), Some(v)) = (self.renderer.as_deref_mut(), self.views.take()) {
            // A frame foreseen for a step that never came: read it back, freeing its buffers.
            if let Some((_, _, sub)) = self.speculative.take() {
                let _ = r.collect(sub);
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
