use nalgebra::{Matrix2, Matrix4, Point2, Point3, Vector2};

use super::error::CameraError;

/// Brown–Conrady lens distortion, with OpenCV's coefficient order (k1, k2, p1, p2, k3).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distortion {
    #[serde(default)]
    pub k1: f64,
    #[serde(default)]
    pub k2: f64,
    #[serde(default)]
    pub p1: f64,
    #[serde(default)]
    pub p2: f64,
    #[serde(default)]
    pub k3: f64,
}

impl Distortion {
    pub fn is_zero(&self) -> bool {
        *self == Distortion::default()
    }

    /// Distorts undistorted normalized coordinates (x, y) as OpenCV's `projectPoints` does.
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// d(distort)/d(x, y).
    pub fn jacobian(&self, p: Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r2)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dxdx = radial + x * dr * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxdy = x * dr * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dydx = y * dr * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dydy = radial + y * dr * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        Matrix2::new(dxdx, dxdy, dydx, dydy)
    }

    /// Inverts [`Distortion::distort`] by Newton's method from the distorted point; converges to
    /// machine precision for any lens whose distortion is monotonic over the image.
    /// Returns None when the iteration does not converge (a point outside the invertible region).
    pub fn undistort(&self, distorted: Vector2<f64>) -> Option<Vector2<f64>> {
        if self.is_zero() {
            return Some(distorted);
        }
        let mut p = distorted;
        for _ in 0..50 {
            let r = self.distort(p) - distorted;
            if r.norm() < 1e-15 {
                return Some(p);
            }
            let step = self.jacobian(p).try_inverse()? * r;
            p -= step;
            if step.norm() < 1e-16 {
                return Some(p);
            }
        }
        ((self.distort(p) - distorted).norm() < 1e-12).then_some(p)
    }
}

/// Pinhole intrinsics with OpenCV's conventions: the centre of pixel (i, j) is at (u, v) = (i, j),
/// u = fx·X/Z + cx, v = fy·Y/Z + cy in the camera's optical frame (x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default, skip_serializing_if = "Distortion::is_zero")]
    pub distortion: Distortion,
}

impl Default for Intrinsics {
    /// The default camera: 640 × 480, f = 600 px, principal point at the image centre.
    fn default() -> Self {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 600.0,
            fy: 600.0,
            cx: 319.5,
            cy: 239.5,
            distortion: Distortion::default(),
        }
    }
}

impl Intrinsics {
    /// Checks that the intrinsics describe a usable camera.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::Invalid(format!("image size {}x{} must be positive", self.width, self.height)));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CameraError::Invalid(format!("{name} = {v} must be a positive focal length in pixels")));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(CameraError::Invalid(format!("{name} = {v} must be finite")));
            }
        }
        let d = self.distortion;
        if ![d.k1, d.k2, d.p1, d.p2, d.k3].iter().all(|c| c.is_finite()) {
            return Err(CameraError::Invalid("distortion coefficients must be finite".into()));
        }
        Ok(())
    }

    /// Normalized (undistorted) coordinates to pixels, applying the lens distortion.
    pub fn pixel_from_normalized(&self, n: Vector2<f64>) -> Point2<f64> {
        let d = self.distortion.distort(n);
        Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// Pixels to normalized (undistorted) coordinates; None where the lens model cannot be inverted.
    pub fn normalized_from_pixel(&self, p: Point2<f64>) -> Option<Vector2<f64>> {
        let d = Vector2::new((p.x - self.cx) / self.fx, (p.y - self.cy) / self.fy);
        self.distortion.undistort(d)
    }

    /// Projects a point of the optical frame to pixels; None behind or on the camera plane.
    pub fn project(&self, point_in_camera: &Point3<f64>) -> Option<Point2<f64>> {
        (point_in_camera.z > 0.0).then(|| {
            self.pixel_from_normalized(Vector2::new(
                point_in_camera.x / point_in_camera.z,
                point_in_camera.y / point_in_camera.z,
            ))
        })
    }

    /// The point of the optical frame at depth Z (along the optical axis) that projects to `pixel`.
    pub fn unproject(&self, pixel: Point2<f64>, depth: f64) -> Option<Point3<f64>> {
        let n = self.normalized_from_pixel(pixel)?;
        Some(Point3::new(n.x * depth, n.y * depth, depth))
    }

    /// Whether a pixel position lies inside the image (pixel centres run 0..width-1).
    pub fn contains(&self, p: &Point2<f64>, margin: f64) -> bool {
        p.x >= -0.5 + margin
            && p.y >= -0.5 + margin
            && p.x <= self.width as f64 - 0.5 - margin
            && p.y <= self.height as f64 - 0.5 - margin
    }

    /// wgpu clip space from the optical frame: reproduces the OpenCV pinhole exactly,
    /// with depth in 0..1 between `near` and `far` (compare Less). The +0.5 moves OpenCV's integer
    /// pixel centres onto wgpu's half-integer ones. Distortion is not representable here; the
    /// renderer applies it in a remap pass.
    pub fn clip_from_camera(&self, near: f64, far: f64) -> Matrix4<f64> {
        let (w, h) = (self.width as f64, self.height as f64);
        Matrix4::new(
            2.0 * self.fx / w,
            0.0,
            2.0 * (self.cx + 0.5) / w - 1.0,
            0.0,
            0.0,
            -2.0 * self.fy / h,
            1.0 - 2.0 * (self.cy + 0.5) / h,
            0.0,
            0.0,
            0.0,
            far / (far - near),
            -far * near / (far - near),
            0.0,
            0.0,
            1.0,
            0.0,
        )
    }

    /// The same camera with its focal lengths and principal point scaled (for supersampling).
    pub fn scaled(&self, factor: u32) -> Intrinsics {
        let k = factor as f64;
        Intrinsics {
            width: self.width * factor,
            height: self.height * factor,
            fx: self.fx * k,
            fy: self.fy * k,
            // Pixel centre i maps to the centre of the k×k block: (i + 0.5)·k − 0.5.
            cx: (self.cx + 0.5) * k - 0.5,
            cy: (self.cy + 0.5) * k - 0.5,
            distortion: self.distortion,
        }
    }
}
