//! Image remapping for lens distortion: the renderer draws a pinhole image and remaps it through
//! the true lens (a truly distorted sensor); the vision stage can remap a distorted image back to
//! a pinhole one through its model of the lens (rectification). Bilinear, on 8-bit gray.

use nalgebra::{Point2, Vector2};

use super::intrinsics::Intrinsics;

/// A precomputed bilinear remap from a source image to a destination image.
#[derive(Debug, Clone)]
pub struct Remap {
    src_width: u32,
    src_height: u32,
    /// Per destination pixel: source x, y (pixel centres at integers), or NaN outside.
    taps: Vec<[f32; 2]>,
}

impl Remap {
    /// The remap that turns a pinhole rendering into the image of the distorted camera `camera`,
    /// and the pinhole camera to render with: the same focal lengths, on a canvas large enough to
    /// hold every ray the distorted image sees.
    pub fn distorting(camera: &Intrinsics) -> (Intrinsics, Remap) {
        let (w, h) = (camera.width, camera.height);
        let ray = |u: f64, v: f64| camera.normalized_from_pixel(Point2::new(u, v));
        // Bounds of the undistorted rays over the image border.
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        let mut visit = |u: f64, v: f64| {
            if let Some(n) = ray(u, v) {
                x0 = x0.min(n.x);
                x1 = x1.max(n.x);
                y0 = y0.min(n.y);
                y1 = y1.max(n.y);
            }
        };
        for i in 0..=w {
            visit(i as f64 - 0.5, -0.5);
            visit(i as f64 - 0.5, h as f64 - 0.5);
        }
        for j in 0..=h {
            visit(-0.5, j as f64 - 0.5);
            visit(w as f64 - 0.5, j as f64 - 0.5);
        }
        let margin = 2.0;
        let left = (-x0 * camera.fx).max(camera.cx + 0.5) + margin;
        let top = (-y0 * camera.fy).max(camera.cy + 0.5) + margin;
        let right = (x1 * camera.fx).max(w as f64 - 0.5 - camera.cx) + margin;
        let bottom = (y1 * camera.fy).max(h as f64 - 0.5 - camera.cy) + margin;
        let pinhole = Intrinsics {
            width: (left + right).ceil() as u32,
            height: (top + bottom).ceil() as u32,
            fx: camera.fx,
            fy: camera.fy,
            cx: left - 0.5,
            cy: top - 0.5,
            distortion: Default::default(),
        };
        let mut taps = Vec::with_capacity((w * h) as usize);
        for j in 0..h {
            for i in 0..w {
                taps.push(match ray(i as f64, j as f64) {
                    Some(n) => {
                        let p = pinhole.pixel_from_normalized(n);
                        [p.x as f32, p.y as f32]
                    }
                    None => [f32::NAN; 2],
                });
            }
        }
        (pinhole, Remap { src_width: pinhole.width, src_height: pinhole.height, taps })
    }

    /// The remap that turns an image of the distorted camera `camera` into the pinhole image of
    /// the same size and focal lengths (what a pinhole camera at the same pose would see).
    pub fn rectifying(camera: &Intrinsics) -> Remap {
        let pinhole = Intrinsics { distortion: Default::default(), ..*camera };
        let mut taps = Vec::with_capacity((camera.width * camera.height) as usize);
        for j in 0..camera.height {
            for i in 0..camera.width {
                #[expect(
                    clippy::expect_used,
                    reason = "the ideal pinhole has no distortion to invert: every pixel has a ray"
                )]
                let n = pinhole.normalized_from_pixel(Point2::new(i as f64, j as f64)).expect("pinhole");
                let p = camera.pixel_from_normalized(Vector2::new(n.x, n.y));
                taps.push([p.x as f32, p.y as f32]);
            }
        }
        Remap { src_width: camera.width, src_height: camera.height, taps }
    }

    /// Size of the source image this remap reads.
    pub fn source_size(&self) -> (u32, u32) {
        (self.src_width, self.src_height)
    }

    /// Resamples `src` (rows of `source_size().0` bytes) into `dst`; pixels that see nothing are 0.
    pub fn apply(&self, src: &[u8], dst: &mut [u8]) {
        self.resample(src, dst, |v| v as f32, |v| (v + 0.5).clamp(0.0, 255.0) as u8, 0);
    }

    /// The bilinear taps of every output pixel over `src`, each sample read through `read` and
    /// the result written through `write` (`none` where the pixel sees nothing).
    fn resample<S: Copy, D: Copy>(
        &self,
        src: &[S],
        dst: &mut [D],
        read: impl Fn(S) -> f32,
        write: impl Fn(f32) -> D,
        none: D,
    ) {
        let (w, h) = (self.src_width as i32, self.src_height as i32);
        let at = |x: i32, y: i32| read(src[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize]);
        for (out, &[x, y]) in dst.iter_mut().zip(&self.taps) {
            if !x.is_finite() {
                *out = none;
                continue;
            }
            let (xf, yf) = (x.floor(), y.floor());
            let (ax, ay) = (x - xf, y - yf);
            let (xi, yi) = (xf as i32, yf as i32);
            let v = at(xi, yi) * (1.0 - ax) * (1.0 - ay)
                + at(xi + 1, yi) * ax * (1.0 - ay)
                + at(xi, yi + 1) * (1.0 - ax) * ay
                + at(xi + 1, yi + 1) * ax * ay;
            *out = write(v);
        }
    }

    /// [`Remap::apply`] on levels in linear light: the same bilinear taps, nothing rounded or
    /// clamped.
    pub fn apply_levels(&self, src: &[f32], dst: &mut [f32]) {
        self.resample(src, dst, |v| v, |v| v, 0.0);
    }
}
