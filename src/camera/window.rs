//! Rectangles of a camera's image: the areas of interest that a tracking detector reads and that
//! the renderer can render alone.

/// Columns `x .. x + width` and rows `y .. y + height` of an image, in whole pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct PixelRect {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl PixelRect {
    pub fn new(x: u32, y: u32, width: u32, height: u32) -> Self {
        PixelRect { x, y, width, height }
    }

    /// The whole of a `width × height` image.
    pub fn full(width: u32, height: u32) -> Self {
        PixelRect { x: 0, y: 0, width, height }
    }

    /// One past the last column.
    pub fn right(&self) -> u32 {
        self.x + self.width
    }

    /// One past the last row.
    pub fn bottom(&self) -> u32 {
        self.y + self.height
    }

    pub fn area(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }

    /// Whether every pixel of `other` lies in this rectangle.
    pub fn contains(&self, other: &PixelRect) -> bool {
        other.x >= self.x && other.y >= self.y && other.right() <= self.right() && other.bottom() <= self.bottom()
    }

    /// The pixels of the continuous box `[x0, x1] × [y0, y1]` (pixel `i` spans `[i, i + 1)`),
    /// clipped to a `width × height` image; None when nothing of it lies in the image.
    pub fn covering(x0: f64, y0: f64, x1: f64, y1: f64, width: u32, height: u32) -> Option<PixelRect> {
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) || x1 < x0 || y1 < y0 {
            return None;
        }
        let cx0 = x0.floor().max(0.0);
        let cy0 = y0.floor().max(0.0);
        let cx1 = x1.ceil().min(width as f64);
        let cy1 = y1.ceil().min(height as f64);
        if cx1 <= cx0 || cy1 <= cy0 {
            return None;
        }
        Some(PixelRect::new(cx0 as u32, cy0 as u32, (cx1 - cx0) as u32, (cy1 - cy0) as u32))
    }

    /// Copies this rectangle out of an image `stride` pixels wide whose pixels `pixels` hold
    /// the rectangle `of` (the whole image when `of` is `full`): row slices.
    pub fn crop_from(&self, pixels: &[u8], of: &PixelRect) -> Vec<u8> {
        debug_assert!(of.contains(self), "{self:?} outside {of:?}");
        let stride = of.width as usize;
        let mut out = Vec::with_capacity(self.area() as usize);
        for row in self.y..self.bottom() {
            let start = (row - of.y) as usize * stride + (self.x - of.x) as usize;
            out.extend_from_slice(&pixels[start..start + self.width as usize]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covering_clips_to_the_image_and_rounds_outward() {
        assert_eq!(PixelRect::covering(10.2, 5.0, 20.7, 9.5, 640, 480), Some(PixelRect::new(10, 5, 11, 5)));
        assert_eq!(PixelRect::covering(-5.0, -5.0, 700.0, 500.0, 640, 480), Some(PixelRect::full(640, 480)));
        assert_eq!(PixelRect::covering(650.0, 5.0, 700.0, 9.0, 640, 480), None);
        assert_eq!(PixelRect::covering(f64::NAN, 5.0, 700.0, 9.0, 640, 480), None);
    }

    #[test]
    fn a_crop_of_a_crop_is_the_crop_of_the_whole() {
        let full = PixelRect::full(7, 5);
        let pixels: Vec<u8> = (0..35).collect();
        let mid = PixelRect::new(1, 1, 5, 3);
        let inner = PixelRect::new(2, 2, 2, 2);
        assert_eq!(inner.crop_from(&mid.crop_from(&pixels, &full), &mid), inner.crop_from(&pixels, &full));
        assert_eq!(inner.crop_from(&pixels, &full), vec![16, 17, 23, 24]);
        assert!(mid.contains(&inner) && !inner.contains(&mid));
    }
}
