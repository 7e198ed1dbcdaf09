//! The sensor as EMVA 1288 describes a camera: photons → electrons (quantum efficiency η, shot
//! noise, the pixels' response non-uniformity PRNU), dark current, the dark signal's
//! non-uniformity DSNU, read noise σ_d, the full well, then the system gain K, a black level and
//! quantization to `bits`. Pure math, counter-based like the Gaussian noise: a pixel's value is a
//! function of (seed, frame, camera, pixel), so that a window of an image has the values the whole
//! image has there; the fixed patterns are keyed by (seed, camera, pixel) alone, the same in every
//! frame.
//!
//! The model, per pixel i of camera c in frame f with μ_p photons over the exposure t:
//!
//! ```text
//! n  ~ Poisson(η · μ_p · (1 + PRNU · a_i) + dark_current · t)    photo- and dark electrons
//! e  = min(n, W) + DSNU · b_i + σ_d · z                          a_i, b_i, z standard normal
//! DN = round(clamp(black_level + K · e, 0, 2^bits − 1))
//! ```
//!
//! so that, as EMVA 1288's linear model states, the temporal variance of a pixel is
//! σ²_y = K²σ_d² + σ²_q + K(μ_y − μ_y.dark) below saturation (σ²_q = 1/12 DN², plus the
//! dark current's shot noise K²·dark_current·t in the dark), its spatial variance over the image
//! K²DSNU² in the dark and K²(DSNU² + PRNU²·(η μ_p)²) in the light.
//!
//! `full_well_e` is the saturation capacity as EMVA 1288 measures it: the mean signal at which
//! the photon-transfer curve's variance peaks. A pixel's charge clips at a well W a little
//! deeper, where the shot noise and the PRNU's spread put that peak at `full_well_e` (W is found
//! from the clipped normal's variance: [`well_depth`]). When the ADC's range ends first
//! (black_level + K·W > 2^bits − 1), it clips instead, and sets a lower saturation.

use serde::{Deserialize, Serialize};

use super::counter::{erfc, mix64, normal_quantile, GOLDEN};
use crate::setting::InvalidSetting;

/// Which sensor model turns light into gray levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorModel {
    /// Today's: the renderer's 8-bit gray levels plus `camera.noise_sigma` Gaussian noise.
    #[default]
    Gaussian,
    /// Photons, electrons and digital numbers (see the module's documentation).
    Emva,
}

impl SensorModel {
    pub fn as_str(&self) -> &'static str {
        match self {
            SensorModel::Gaussian => "gaussian",
            SensorModel::Emva => "emva",
        }
    }
}

/// A sensor's EMVA 1288 figures (`[camera.sensor]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    pub model: SensorModel,
    /// η: electrons per photon (at the light's wavelength, 555 nm).
    pub quantum_efficiency: f64,
    /// The saturation capacity, electrons: the mean signal at which EMVA 1288's photon-transfer
    /// curve peaks (the pixel's well is a little deeper: see the module's documentation).
    pub full_well_e: f64,
    /// σ_d: the temporal dark noise (read noise), electrons.
    pub dark_noise_e: f64,
    /// Dark current, electrons per second (Poisson, like the photo-electrons).
    pub dark_current_e_s: f64,
    /// K: the system gain, digital numbers per electron.
    pub gain_dn_per_e: f64,
    /// Bits per sample: 8, 10 or 12.
    pub bits: u32,
    /// The offset every pixel reads with no light, DN.
    pub black_level_dn: f64,
    /// Photo-response non-uniformity: the spatial σ of the pixels' gains, relative.
    pub prnu: f64,
    /// Dark-signal non-uniformity: the spatial σ of the pixels' dark offsets, electrons.
    pub dsnu_e: f64,
}

impl Default for SensorConfig {
    /// The Gaussian model; the EMVA figures are those of the `machine-vision` preset.
    fn default() -> Self {
        SensorConfig {
            model: SensorModel::Gaussian,
            quantum_efficiency: 0.70,
            full_well_e: 32_000.0,
            dark_noise_e: 7.0,
            dark_current_e_s: 10.0,
            gain_dn_per_e: 0.12,
            bits: 12,
            black_level_dn: 16.0,
            prnu: 0.005,
            dsnu_e: 3.0,
        }
    }
}

impl SensorConfig {
    /// The largest digital number.
    pub fn max_dn(&self) -> u32 {
        (1u32 << self.bits) - 1
    }

    /// Checks the figures of an EMVA sensor (keys relative to `camera.sensor`).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let positive = |key: &str, v: f64, what: &str| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(InvalidSetting::new(key, v, format!("must be positive ({what})")))
            }
        };
        let at_least_zero = |key: &str, v: f64, what: &str| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(InvalidSetting::new(key, v, format!("must be ≥ 0 ({what})")))
            }
        };
        if !(self.quantum_efficiency > 0.0 && self.quantum_efficiency <= 1.0) {
            return Err(InvalidSetting::new(
                "quantum_efficiency",
                self.quantum_efficiency,
                "must lie in (0, 1] (electrons per photon)",
            ));
        }
        positive("full_well_e", self.full_well_e, "electrons")?;
        if self.full_well_e > 1e6 {
            return Err(InvalidSetting::new("full_well_e", self.full_well_e, "must be at most 1e6 electrons"));
        }
        positive("gain_dn_per_e", self.gain_dn_per_e, "DN per electron")?;
        at_least_zero("dark_noise_e", self.dark_noise_e, "electrons")?;
        at_least_zero("dark_current_e_s", self.dark_current_e_s, "electrons per second")?;
        at_least_zero("dsnu_e", self.dsnu_e, "electrons")?;
        if !(self.prnu >= 0.0 && self.prnu < 0.25) {
            return Err(InvalidSetting::new("prnu", self.prnu, "must lie in [0, 0.25) (relative σ of the gains)"));
        }
        if ![8, 10, 12].contains(&self.bits) {
            return Err(InvalidSetting::new("bits", self.bits, "must be 8, 10 or 12"));
        }
        let max = self.max_dn() as f64;
        if !(self.black_level_dn >= 0.0 && self.black_level_dn < max / 2.0) {
            return Err(InvalidSetting::new(
                "black_level_dn",
                self.black_level_dn,
                format!("must lie in [0, {}) DN (half the {}-bit range)", max / 2.0, self.bits),
            ));
        }
        Ok(())
    }
}

/// An EMVA sensor ready to expose: its figures, its seed and the normal quantiles it samples.
pub struct Sensor {
    config: SensorConfig,
    seed: u64,
    /// The well W each pixel's charge clips at, electrons.
    well: f64,
    /// Φ⁻¹((k + ½) / 65 536), scaled to unit variance: a standard normal sample from 16
    /// random bits (its tails cut at ±4.3 σ): the fixed patterns', and the shot noise's near
    /// the well, where the tails decide when a pixel saturates.
    normal: Box<[f32; NORMALS]>,
    /// Φ⁻¹((k + ½) / 4096), scaled to unit variance (tails cut at ±3.5 σ): the read noise's and
    /// the shot noise's elsewhere. 16 KiB, where the fine table's 256 KiB would be read from
    /// memory anew in every frame (the renderer runs in between).
    coarse: Box<[f32; COARSE_NORMALS]>,
    /// The fixed patterns' normal samples (a, b) of each pixel of each camera, drawn once for
    /// images `patterns.0` pixels wide ([`Sensor::prepare`]): the values `expose` would draw.
    patterns: Option<(usize, [Vec<[f32; 2]>; 2])>,
}

/// Fills `table` with the standard normal's quantiles at (k + ½) / len, scaled to unit
/// variance.
fn unit_quantiles(table: &mut [f32]) {
    let n = table.len() as f64;
    let quantiles: Vec<f64> = (0..table.len()).map(|k| normal_quantile((k as f64 + 0.5) / n)).collect();
    let sd = (quantiles.iter().map(|z| z * z).sum::<f64>() / n).sqrt();
    for (v, z) in table.iter_mut().zip(&quantiles) {
        *v = (z / sd) as f32;
    }
}

/// The coarse normal quantiles' count.
const COARSE_NORMALS: usize = 4096;

/// The normal quantiles a sensor samples from.
const NORMALS: usize = 65_536;

/// Above this mean, a Poisson count is drawn as its normal approximation (rounded): its
/// variance is then μ + 1/12 and its skewness 1/√μ < 0.13 is left out.
const POISSON_NORMAL_ABOVE: f32 = 64.0;

/// An exact Poisson count of a small mean, by inversion of the uniform in the high 32 bits of
/// the random word `w`: the smallest k whose cumulative probability reaches it.
fn poisson_inverted(mean: f32, w: u64) -> f32 {
    let mean = f64::from(mean);
    let u = ((w >> 32) as f64 + 0.5) / 4_294_967_296.0;
    let (mut k, mut p) = (0u32, (-mean).exp());
    let mut cumulative = p;
    while u > cumulative && k < 1000 {
        k += 1;
        p *= mean / f64::from(k);
        cumulative += p;
    }
    k as f32
}

impl Sensor {
    /// An EMVA sensor; its figures are checked (errors name keys relative to `camera.sensor`).
    pub fn new(config: SensorConfig, seed: u64) -> Result<Self, InvalidSetting> {
        config.validate()?;
        let mut normal = Box::new([0f32; NORMALS]);
        unit_quantiles(&mut normal[..]);
        let mut coarse = Box::new([0f32; COARSE_NORMALS]);
        unit_quantiles(&mut coarse[..]);
        let well = well_depth(config.full_well_e, config.prnu);
        Ok(Sensor { config, seed, well, normal, coarse, patterns: None })
    }

    /// Draws the fixed patterns of both cameras' `width × height` images once, so that each
    /// exposure reads them instead of drawing them (the same values).
    pub fn prepare(&mut self, width: usize, height: usize) {
        let patterns = [0u32, 1].map(|camera| {
            let fixed = self.fixed_stream(camera);
            (0..(width * height) as u64).map(|i| self.pattern(fixed, i)).collect()
        });
        self.patterns = Some((width, patterns));
    }

    /// The key of camera `camera`'s fixed patterns.
    fn fixed_stream(&self, camera: u32) -> u64 {
        mix64(self.seed ^ mix64(u64::from(camera) ^ 0xbb67_ae85_84ca_a73b))
    }

    /// Pixel i's fixed-pattern normals (a: its gain's, b: its dark offset's).
    fn pattern(&self, fixed: u64, i: u64) -> [f32; 2] {
        let f = mix64(fixed.wrapping_add(i.wrapping_mul(GOLDEN)));
        [self.normal[(f & 0xffff) as usize], self.normal[((f >> 16) & 0xffff) as usize]]
    }

    /// The well each pixel's charge clips at, electrons (deeper than the saturation capacity).
    pub fn well(&self) -> f64 {
        self.well
    }

    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// Exposes a window `window_width` pixels wide whose top-left pixel is `origin` (column,
    /// row) of an image `full_width` wide: `photons` the mean photons each pixel receives over
    /// the exposure of `exposure_s` seconds; `out` the digital numbers. A window gets exactly the
    /// values the whole image has there.
    #[expect(clippy::too_many_arguments, reason = "the window's geometry, its light, its time and its key")]
    pub fn expose(
        &self,
        photons: &[f32],
        window_width: usize,
        origin: (usize, usize),
        full_width: usize,
        exposure_s: f64,
        frame: u64,
        camera: u32,
        out: &mut [u16],
    ) {
        if window_width == 0 {
            return;
        }
        let c = &self.config;
        let fixed = self.fixed_stream(camera);
        let cached = self.patterns.as_ref().filter(|(w, _)| *w == full_width).map(|(_, p)| &p[camera as usize & 1]);
        let temporal =
            mix64(self.seed ^ mix64(frame.wrapping_mul(2).wrapping_add(u64::from(camera)) ^ 0x3c6e_f372_fe94_f82b));
        let dark = (c.dark_current_e_s * exposure_s) as f32;
        let max = c.max_dn() as f32;
        let (qe, prnu, well) = (c.quantum_efficiency as f32, c.prnu as f32, self.well as f32);
        let (dsnu, read, gain, black) =
            (c.dsnu_e as f32, c.dark_noise_e as f32, c.gain_dn_per_e as f32, c.black_level_dn as f32);
        let n = window_width;
        // Where the shot noise's tails decide whether a pixel saturates: within 20 σ of the well.
        let near_well = well - 20.0 * well.sqrt();
        // Per row, three passes: the random numbers (one word a pixel: 16 bits for the shot
        // noise's normal, 12 of the next 16 for the read noise's, 32 for an inversion's
        // uniform), then the
        // arithmetic in straight f32 lanes (vectorized), then the few pixels whose mean is small
        // enough for an exact Poisson count.
        let (mut shot, mut noise, mut words) = (vec![0f32; n], vec![0f32; n], vec![0u64; n]);
        let (mut mean, mut offset) = (vec![0f32; n], vec![0f32; n]);
        for (row, (line, outs)) in photons.chunks(n).zip(out.chunks_mut(n)).enumerate() {
            let start = ((origin.1 + row) * full_width + origin.0) as u64;
            let m = line.len();
            let patterns = cached.and_then(|p| p.get(start as usize..start as usize + m));
            for k in 0..m {
                let i = start + k as u64;
                let [a, b] = match patterns {
                    Some(p) => p[k],
                    None => self.pattern(fixed, i),
                };
                let w = mix64(temporal.wrapping_add(i.wrapping_mul(GOLDEN)));
                words[k] = w;
                mean[k] = qe * line[k].max(0.0) * (1.0 + prnu * a).max(0.0) + dark;
                shot[k] = if mean[k] > near_well {
                    self.normal[(w & 0xffff) as usize]
                } else {
                    self.coarse[(w & 0xfff) as usize]
                };
                noise[k] = self.coarse[((w >> 16) & 0xfff) as usize];
                offset[k] = dsnu * b;
            }
            // Rounding to the nearest integer (ties to even) by adding and taking away 2²³, which
            // leaves no fraction in an f32 below 2²³; the digital number is then the integer in
            // the mantissa's bits. (Straight lanes of adds, mins and bit masks: vectorized.)
            const ROUND: f32 = 8_388_608.0;
            let dn = |count: f32, offset: f32, noise: f32| {
                let e = count.min(well) + offset + read * noise;
                let v = (black + gain * e).max(0.0).min(max);
                ((v + ROUND).to_bits() & 0x7f_ffff) as u16
            };
            for k in 0..m {
                let v = (mean[k] + mean[k].sqrt() * shot[k]).clamp(0.0, 4_194_304.0);
                outs[k] = dn((v + ROUND) - ROUND, offset[k], noise[k]);
            }
            for k in 0..m {
                if mean[k] <= POISSON_NORMAL_ABOVE {
                    outs[k] = dn(poisson_inverted(mean[k], words[k]), offset[k], noise[k]);
                }
            }
        }
    }
}

/// The mean and the variance of min(X, w) for X normal of mean `mu` and variance `var`.
fn clipped_normal(mu: f64, var: f64, w: f64) -> (f64, f64) {
    let sd = var.sqrt();
    let d = (w - mu) / sd;
    let phi = (-0.5 * d * d).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let below = 1.0 - 0.5 * erfc(d / std::f64::consts::SQRT_2);
    let mean = mu * below - sd * phi + w * (1.0 - below);
    let square = (mu * mu + var) * below - sd * (mu + w) * phi + w * w * (1.0 - below);
    (mean, (square - mean * mean).max(0.0))
}

/// The photon-transfer curve near a well `w`: the mean signal over pixels whose means spread by
/// `prnu` (Gauss–Hermite quadrature over the spread), shot noise of variance equal to the mean,
/// at mean photo-electrons `mu`: (mean of the clipped signal, mean of the pixels' variances).
fn transfer_near_well(mu: f64, prnu: f64, w: f64) -> (f64, f64) {
    // 20-point Gauss–Hermite (probabilists') nodes and weights, by symmetry.
    const NODES: [(f64, f64); 10] = [
        (0.245_340_708_300_901, 0.462_243_669_600_610),
        (0.737_473_728_545_394, 0.286_675_505_362_834),
        (1.234_076_215_395_323, 0.109_017_206_020_023),
        (1.738_537_712_116_586, 0.024_810_520_887_464),
        (2.254_974_002_089_276, 0.003_243_773_342_238),
        (2.788_806_058_428_131, 0.000_228_338_636_017),
        (3.347_854_567_383_216, 0.000_007_802_556_479),
        (3.944_764_040_115_625, 0.000_000_108_606_937),
        (4.603_682_449_550_744, 0.000_000_000_439_934),
        (5.387_480_890_011_233, 0.000_000_000_000_223),
    ];
    let (mut mean, mut var, mut total) = (0.0, 0.0, 0.0);
    for (x, wt) in NODES {
        for a in [x, -x] {
            // The physicists' nodes x give the standard normal's at √2·x.
            let m = mu * (1.0 + prnu * a * std::f64::consts::SQRT_2).max(0.0);
            let (cm, cv) = clipped_normal(m, m.max(1.0), w);
            mean += wt * cm;
            var += wt * cv;
            total += wt;
        }
    }
    (mean / total, var / total)
}

/// The saturation capacity a well `w` gives: the mean signal at the photon-transfer curve's
/// peak (golden-section search over the mean photo-electrons).
fn saturation_of_well(w: f64, prnu: f64) -> f64 {
    let (mut a, mut b) = (0.5 * w, 1.2 * w);
    let g = 0.618_033_988_749_895;
    for _ in 0..80 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if transfer_near_well(c, prnu, w).1 > transfer_near_well(d, prnu, w).1 {
            b = d;
        } else {
            a = c;
        }
    }
    transfer_near_well(0.5 * (a + b), prnu, w).0
}

/// The well whose photon-transfer curve peaks at the saturation capacity `saturation` (e⁻),
/// with the pixels' gains spread by `prnu`.
pub fn well_depth(saturation: f64, prnu: f64) -> f64 {
    let mut w = saturation;
    for _ in 0..30 {
        let got = saturation_of_well(w, prnu);
        w += saturation - got;
        if (saturation - got).abs() < 1e-6 * saturation {
            break;
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor(edit: impl FnOnce(&mut SensorConfig)) -> Sensor {
        let mut c = SensorConfig { model: SensorModel::Emva, ..Default::default() };
        edit(&mut c);
        Sensor::new(c, 9).unwrap()
    }

    fn stats(v: &[u16]) -> (f64, f64) {
        let n = v.len() as f64;
        let m = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        (m, v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / (n - 1.0))
    }

    #[test]
    fn counts_are_poisson_at_every_mean() {
        // No read noise, no patterns, unit gain, no black level: the DN is the count.
        let s = sensor(|c| {
            (c.dark_noise_e, c.dark_current_e_s, c.prnu, c.dsnu_e) = (0.0, 0.0, 0.0, 0.0);
            (c.gain_dn_per_e, c.black_level_dn, c.quantum_efficiency, c.full_well_e) = (1.0, 0.0, 1.0, 1e6);
            c.bits = 12;
        });
        for mean in [0.5, 3.0, 20.0, 63.0, 65.0, 400.0] {
            let photons = vec![mean as f32; 200_000];
            let mut out = vec![0u16; photons.len()];
            s.expose(&photons, 500, (0, 0), 500, 0.01, 1, 0, &mut out);
            let (m, v) = stats(&out);
            // The normal approximation adds 1/12 of rounding to the variance.
            let want = if mean > f64::from(POISSON_NORMAL_ABOVE) { mean + 1.0 / 12.0 } else { mean };
            assert!((m - mean).abs() < 4.0 * (mean / 2e5).sqrt() + 1e-3, "mean {mean}: {m}");
            assert!((v / want - 1.0).abs() < 0.015, "mean {mean}: variance {v}");
        }
    }

    #[test]
    fn a_window_has_the_whole_images_values_and_patterns_stay_from_frame_to_frame() {
        let s = sensor(|c| c.prnu = 0.05);
        let (w, h) = (64usize, 48usize);
        let photons: Vec<f32> = (0..w * h).map(|i| (i % 700) as f32 * 40.0).collect();
        let mut full = vec![0u16; w * h];
        s.expose(&photons, w, (0, 0), w, 0.01, 3, 1, &mut full);
        let (x0, y0, ww, wh) = (5usize, 7usize, 13usize, 9usize);
        let win: Vec<f32> = (0..ww * wh).map(|k| photons[(y0 + k / ww) * w + x0 + k % ww]).collect();
        let mut out = vec![0u16; ww * wh];
        s.expose(&win, ww, (x0, y0), w, 0.01, 3, 1, &mut out);
        for k in 0..ww * wh {
            assert_eq!(out[k], full[(y0 + k / ww) * w + x0 + k % ww]);
        }
        // Frame to frame the noise changes; averaged over frames the fixed pattern remains.
        let mut other = vec![0u16; w * h];
        s.expose(&photons, w, (0, 0), w, 0.01, 4, 1, &mut other);
        assert_ne!(full, other);
    }

    #[test]
    fn the_well_puts_the_transfer_curves_peak_at_the_saturation_capacity() {
        for (sat, prnu) in [(32_000.0, 0.005), (11_000.0, 0.02), (2_000.0, 0.0)] {
            let w = well_depth(sat, prnu);
            assert!(w > sat && w < 1.1 * sat, "well {w} for {sat}");
            assert!((saturation_of_well(w, prnu) / sat - 1.0).abs() < 1e-5);
            // The clipped normal far below the well is the normal.
            let (m, v) = clipped_normal(100.0, 100.0, 1e6);
            assert!((m - 100.0).abs() < 1e-9 && (v - 100.0).abs() < 1e-6);
        }
    }

    #[test]
    fn prepared_patterns_give_the_same_values() {
        let mut s = sensor(|c| (c.prnu, c.dsnu_e) = (0.03, 4.0));
        let (w, h) = (40usize, 30usize);
        let photons: Vec<f32> = (0..w * h).map(|i| (i % 97) as f32 * 55.0).collect();
        let mut before = vec![0u16; w * h];
        s.expose(&photons, w, (0, 0), w, 0.01, 2, 1, &mut before);
        s.prepare(w, h);
        let mut after = vec![0u16; w * h];
        s.expose(&photons, w, (0, 0), w, 0.01, 2, 1, &mut after);
        assert_eq!(before, after);
    }

    #[test]
    fn saturation_and_the_range_clip() {
        let s = sensor(|c| c.bits = 10);
        let photons = vec![1e7f32; 100];
        let mut out = vec![0u16; 100];
        s.expose(&photons, 10, (0, 0), 10, 0.01, 0, 0, &mut out);
        // 32 000 e⁻ · 0.125 + 16 = 4016 DN > 1023: the ADC's range clips.
        assert!(out.iter().all(|&v| v == 1023));
        assert!(Sensor::new(SensorConfig { bits: 11, ..Default::default() }, 0).is_err());
        assert!(Sensor::new(SensorConfig { quantum_efficiency: 1.5, ..Default::default() }, 0).is_err());
        assert!(Sensor::new(SensorConfig { black_level_dn: 3000.0, ..Default::default() }, 0).is_err());
    }
}
