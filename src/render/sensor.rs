//! The sensor model applied to rendered gray images before vision: seeded Gaussian pixel noise.

use crate::camera::counter::{mix64, normal_quantile, GOLDEN};
use crate::setting::InvalidSetting;

/// Seeded additive Gaussian noise of σ gray levels, rounded and clamped to 0..255.
///
/// The noise is a function of the pixel: counter-based, keyed by (seed, frame, camera, pixel),
/// so that any window of an image (an area of interest) gets exactly the noise the full image
/// would have there, and the noise of one frame does not depend on what was drawn before it.
/// The key (seed, frame, camera) picks a SplitMix64 stream; pixel i of the full image (row-major)
/// reads 16 bits of its word i/4. Each sample is the normal quantile at that 16-bit uniform level,
/// read from a table: the distribution is the normal one quantized to 65 536 equally likely
/// values, tails cut at ±4.3 σ.
pub struct PixelNoise {
    seed: u64,
    /// σ·Φ⁻¹((k + ½) / 65 536) + ½ (the ½ rounds by truncation), or None without noise.
    table: Option<Box<[f32; 65_536]>>,
}

impl PixelNoise {
    /// `sigma` in gray levels; 0 disables the noise. Errors on a negative or non-finite σ.
    pub fn new(sigma: f64, seed: u64) -> Result<Self, InvalidSetting> {
        if !(sigma >= 0.0 && sigma.is_finite()) {
            return Err(InvalidSetting::new(
                "camera.noise_sigma",
                sigma,
                "must be a non-negative noise σ in gray levels",
            ));
        }
        let table = (sigma > 0.0).then(|| {
            let mut t = Box::new([0f32; 65_536]);
            for (k, v) in t.iter_mut().enumerate() {
                *v = (sigma * normal_quantile((k as f64 + 0.5) / 65_536.0) + 0.5) as f32;
            }
            t
        });
        Ok(PixelNoise { seed, table })
    }

    /// Adds the noise of `frame` and `camera` to a whole image `width` pixels wide.
    pub fn apply(&self, pixels: &mut [u8], width: usize, frame: u64, camera: u32) {
        self.apply_window(pixels, width, (0, 0), width, frame, camera);
    }

    /// Adds the noise to a window `window_width` pixels wide whose top-left pixel is `origin`
    /// (column, row) of an image `full_width` pixels wide: the same values the full image gets
    /// at those pixels.
    pub fn apply_window(
        &self,
        pixels: &mut [u8],
        window_width: usize,
        origin: (usize, usize),
        full_width: usize,
        frame: u64,
        camera: u32,
    ) {
        let Some(table) = &self.table else { return };
        if window_width == 0 {
            return;
        }
        let stream =
            mix64(self.seed ^ mix64(frame.wrapping_mul(2).wrapping_add(camera as u64) ^ 0x6a09_e667_f3bc_c909));
        let word = |block: u64| mix64(stream.wrapping_add(block.wrapping_mul(GOLDEN)));
        // Round half up by truncation after the clamp (the table holds the ½).
        let add = |p: &mut u8, bits: u64| *p = (*p as f32 + table[(bits & 0xffff) as usize]).clamp(0.0, 255.0) as u8;
        for (row, line) in pixels.chunks_mut(window_width).enumerate() {
            let start = ((origin.1 + row) * full_width + origin.0) as u64;
            // The pixels before the row's first whole word, the whole words (four pixels
            // each), the pixels after.
            let head = (((4 - (start & 3)) & 3) as usize).min(line.len());
            let (first, rest) = line.split_at_mut(head);
            let w = word(start >> 2);
            for (k, p) in first.iter_mut().enumerate() {
                add(p, w >> (16 * ((start + k as u64) & 3)));
            }
            let aligned = start + head as u64;
            let whole = rest.len() / 4 * 4;
            let mut quads = rest.chunks_exact_mut(4);
            for (q, quad) in (&mut quads).enumerate() {
                let w = word((aligned >> 2) + q as u64);
                for (j, p) in quad.iter_mut().enumerate() {
                    add(p, w >> (16 * j));
                }
            }
            let tail = quads.into_remainder();
            let at = aligned + whole as u64;
            let w = word(at >> 2);
            for (k, p) in tail.iter_mut().enumerate() {
                add(p, w >> (16 * k));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_reference_values() {
        // Φ⁻¹ at reference probabilities (published tables).
        for (p, x) in [
            (0.5, 0.0),
            (0.975, 1.959_963_984_540_054),
            (0.841_344_746_068_542_9, 1.0),
            (0.001, -3.090_232_306_167_813_5),
            (1e-5, -4.264_890_793_922_602),
        ] {
            assert!((normal_quantile(p) - x).abs() < 1e-6, "{p}: {} vs {x}", normal_quantile(p));
        }
    }

    #[test]
    fn noise_has_the_asked_sigma_and_normal_tails_and_repeats_with_its_seed() {
        let sigma = 7.0;
        let mut img = vec![128u8; 1 << 20];
        PixelNoise::new(sigma, 5).unwrap().apply(&mut img, 1024, 0, 0);
        let n = img.len() as f64;
        let d: Vec<f64> = img.iter().map(|&p| p as f64 - 128.0).collect();
        let mean = d.iter().sum::<f64>() / n;
        // Rounding to whole gray levels adds 1/12 to the variance (Sheppard).
        let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n - 1.0 / 12.0).sqrt();
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((sd - sigma).abs() < 0.03, "sd {sd}");
        // P(|x| > 2σ) = 4.55 %; with whole levels, |d| ≥ 15 is |x| > 14.5 = 2.07σ: 3.84 %.
        let beyond = d.iter().filter(|x| x.abs() >= 15.0).count() as f64 / n;
        assert!((beyond - 0.0384).abs() < 0.002, "tail {beyond}");
        let mut again = vec![128u8; 1 << 20];
        PixelNoise::new(sigma, 5).unwrap().apply(&mut again, 1024, 0, 0);
        assert_eq!(img, again);
        let mut other = vec![128u8; 1 << 20];
        PixelNoise::new(sigma, 6).unwrap().apply(&mut other, 1024, 0, 0);
        assert_ne!(img, other);
        assert!(PixelNoise::new(-1.0, 0).is_err() && PixelNoise::new(f64::NAN, 0).is_err());
    }

    /// The correlation of two equally long samples.
    fn correlation(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum::<f64>();
        let va = a.iter().map(|x| (x - ma).powi(2)).sum::<f64>();
        let vb = b.iter().map(|y| (y - mb).powi(2)).sum::<f64>();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn neighbouring_pixels_frames_and_cameras_get_independent_noise() {
        let (w, h) = (640, 480);
        let noise = PixelNoise::new(10.0, 3).unwrap();
        let image = |frame: u64, camera: u32| {
            let mut img = vec![128u8; w * h];
            noise.apply(&mut img, w, frame, camera);
            img.iter().map(|&p| p as f64 - 128.0).collect::<Vec<f64>>()
        };
        let a = image(7, 0);
        // Right and lower neighbours, and the pixel four to the right (the next word's lane).
        for (name, shift) in [("right", 1), ("below", w), ("four right", 4)] {
            let r = correlation(&a[..a.len() - shift], &a[shift..]);
            // 300 000 pairs: the standard error of r is 0.0018.
            assert!(r.abs() < 0.008, "{name}: r = {r}");
        }
        for (name, b) in
            [("next frame", image(8, 0)), ("other camera", image(7, 1)), ("frame 1000 later", image(1007, 0))]
        {
            let r = correlation(&a, &b);
            assert!(r.abs() < 0.008, "{name}: r = {r}");
            assert_ne!(a, b, "{name}");
        }
        assert_eq!(a, image(7, 0), "a frame's noise repeats");
    }

    #[test]
    fn a_window_gets_the_noise_of_the_full_image_there() {
        let (w, h) = (640, 480);
        let noise = PixelNoise::new(12.0, 11).unwrap();
        let mut full = vec![100u8; w * h];
        noise.apply(&mut full, w, 42, 1);
        for (x0, y0, ww, wh) in [(0, 0, 640, 480), (3, 5, 125, 125), (517, 401, 123, 79), (1, 0, 1, 1)] {
            let mut window = vec![100u8; ww * wh];
            noise.apply_window(&mut window, ww, (x0, y0), w, 42, 1);
            for row in 0..wh {
                for col in 0..ww {
                    assert_eq!(window[row * ww + col], full[(y0 + row) * w + x0 + col], "window at ({x0}, {y0})");
                }
            }
        }
        // Pixel by pixel, as defined (word i / 4 of the stream, its 16 bits i mod 4), on levels
        // that reach both clamps: what the word-at-a-time loop must give, at every alignment.
        let reference = |img: &mut [u8], ww: usize, (x0, y0): (usize, usize), frame: u64, camera: u32| {
            let table = noise.table.as_ref().unwrap();
            let stream =
                mix64(noise.seed ^ mix64(frame.wrapping_mul(2).wrapping_add(camera as u64) ^ 0x6a09_e667_f3bc_c909));
            for (k, p) in img.iter_mut().enumerate() {
                let i = ((y0 + k / ww) * w + x0 + k % ww) as u64;
                let bits = (mix64(stream.wrapping_add((i >> 2).wrapping_mul(GOLDEN))) >> (16 * (i & 3))) & 0xffff;
                *p = (*p as f32 + table[bits as usize]).clamp(0.0, 255.0) as u8;
            }
        };
        for (x0, y0, ww, wh) in [(0, 0, 640, 3), (1, 2, 3, 4), (2, 7, 6, 2), (3, 1, 9, 5), (5, 0, 1, 3), (636, 9, 4, 2)]
        {
            let levels: Vec<u8> = (0..ww * wh).map(|k| [0u8, 3, 128, 251, 255][k % 5]).collect();
            let (mut a, mut b) = (levels.clone(), levels);
            noise.apply_window(&mut a, ww, (x0, y0), w, 7, 0);
            reference(&mut b, ww, (x0, y0), 7, 0);
            assert_eq!(a, b, "window at ({x0}, {y0}), {ww} wide");
        }
        // No noise: the image is left as it is.
        let mut clean = vec![100u8; 64];
        PixelNoise::new(0.0, 1).unwrap().apply(&mut clean, 8, 0, 0);
        assert!(clean.iter().all(|&p| p == 100));
    }
}
