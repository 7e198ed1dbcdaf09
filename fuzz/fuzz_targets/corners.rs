//! The corner extractor on arbitrary gray images: detection and tracking return corners or a
//! typed failure, never a panic; corners found lie inside the image.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::Point2;
use stereo_servo::vision::{CornerDetector, DetectorConfig};

fuzz_target!(|data: &[u8]| {
    if data.len() < 20 {
        return;
    }
    // Header: width, height (1..=320, 1..=240), four predicted corners for tracking.
    let w = 1 + u16::from_le_bytes([data[0], data[1]]) as u32 % 320;
    let h = 1 + u16::from_le_bytes([data[2], data[3]]) as u32 % 240;
    let predicted: [Point2<f64>; 4] =
        std::array::from_fn(|i| Point2::new(data[4 + 2 * i] as f64 * w as f64 / 255.0, data[5 + 2 * i] as f64 * h as f64 / 255.0));
    let body = &data[12..];
    let pixels: Vec<u8> = (0..(w * h) as usize).map(|k| body[k % body.len()]).collect();
    let img = image::GrayImage::from_raw(w, h, pixels).expect("sized");
    let mut detector = CornerDetector::new(DetectorConfig::default());
    let inside = |q: &[Point2<f64>; 4]| q.iter().all(|p| p.x >= -1.0 && p.y >= -1.0 && p.x <= w as f64 + 1.0 && p.y <= h as f64 + 1.0);
    if let Ok(quad) = detector.detect(&img) {
        assert!(inside(&quad.corners), "{:?} outside {w}x{h}", quad.corners);
    }
    if let Ok(quad) = detector.track(&img, &predicted) {
        assert!(inside(&quad.corners), "{:?} outside {w}x{h}", quad.corners);
    }
});
