//! The sensor model applied to rendered gray images before vision: seeded Gaussian pixel noise.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Seeded additive Gaussian noise of σ gray levels, rounded and clamped to 0..255.
pub struct PixelNoise {
    rng: ChaCha8Rng,
    normal: Option<Normal<f32>>,
}

impl PixelNoise {
    /// `sigma` in gray levels; 0 disables the noise. Errors on a negative or non-finite σ.
    pub fn new(sigma: f64, seed: u64) -> Result<Self, String> {
        if !(sigma >= 0.0 && sigma.is_finite()) {
            return Err(format!("pixel noise σ = {sigma} must be a non-negative number of gray levels"));
        }
        let normal = (sigma > 0.0).then(|| Normal::new(0.0, sigma as f32).expect("σ > 0"));
        Ok(PixelNoise { rng: ChaCha8Rng::seed_from_u64(seed), normal })
    }

    pub fn apply(&mut self, pixels: &mut [u8]) {
        let Some(normal) = self.normal else { return };
        for p in pixels {
            let v = *p as f32 + normal.sample(&mut self.rng);
            *p = v.round().clamp(0.0, 255.0) as u8;
        }
    }
}
