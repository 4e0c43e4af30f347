//! Rng: a small seeded, portable random number generator (PCG32, O'Neill's XSH-RR variant).
//!
//! The same seed gives the same stream on every platform, wasm32 included: the integer stream is pure
//! wrapping `u64` arithmetic, uniforms are exact multiples of 2⁻²⁴, and normals use the Marsaglia polar method
//! with a logarithm written out in IEEE `+ − × ÷` and `sqrt` only (all correctly rounded everywhere), so no
//! platform `libm` enters the stream. Used for k-means++ seeding and for the model's latent `z ~ N(0, I)`.

/// PCG32 multiplier (the reference implementation's 64-bit LCG constant).
const PCG_MULTIPLIER: u64 = 6_364_136_223_846_793_005;

/// A seeded PCG32 generator with a cached second normal from the polar method.
#[derive(Clone, Debug, PartialEq)]
pub struct Rng {
    state: u64,
    increment: u64,
    spare_normal: Option<f32>,
}

impl Rng {
    /// The reference `pcg32_srandom_r(seed, stream)`: two generators with different `stream` values are
    /// independent even with the same `seed`.
    pub fn with_stream(seed: u64, stream: u64) -> Self {
        let mut rng = Rng { state: 0, increment: (stream << 1) | 1, spare_normal: None };
        rng.step();
        rng.state = rng.state.wrapping_add(seed);
        rng.step();
        rng
    }

    /// A generator on the default stream (54, the reference demo's).
    pub fn new(seed: u64) -> Self {
        Self::with_stream(seed, 54)
    }

    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULTIPLIER).wrapping_add(self.increment);
    }

    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.step();
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rotation = (old >> 59) as u32;
        xorshifted.rotate_right(rotation)
    }

    /// Uniform in [0, 1): the top 24 bits, so every value is exact in `f32` and never rounds up to 1.
    pub fn uniform_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform integer in `0..bound` (Lemire's multiply-shift with rejection, so unbiased). `bound == 0` gives 0.
    pub fn below(&mut self, bound: u32) -> u32 {
        if bound == 0 {
            return 0;
        }
        let threshold = bound.wrapping_neg() % bound;
        loop {
            let product = u64::from(self.next_u32()) * u64::from(bound);
            if (product as u32) >= threshold {
                return (product >> 32) as u32;
            }
        }
    }

    /// Standard normal N(0, 1) by the Marsaglia polar method (two normals per accepted pair; the second is cached).
    pub fn normal_f32(&mut self) -> f32 {
        if let Some(spare) = self.spare_normal.take() {
            return spare;
        }
        loop {
            // Uniforms in [-1, 1) built in f64 from exact 24-bit values.
            let u = 2.0 * f64::from(self.uniform_f32()) - 1.0;
            let v = 2.0 * f64::from(self.uniform_f32()) - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let factor = (-2.0 * portable_ln(s) / s).sqrt();
                self.spare_normal = Some((v * factor) as f32);
                return (u * factor) as f32;
            }
        }
    }

    /// Fills `out` with independent standard normals.
    pub fn fill_normal(&mut self, out: &mut [f32]) {
        for x in out.iter_mut() {
            *x = self.normal_f32();
        }
    }
}

/// Natural logarithm of a positive, finite `x` using only IEEE-exact operations, so it is bit-identical on every
/// platform (unlike `f64::ln`, which calls the platform's libm). Accurate to a few ulps, ample for sampling.
fn portable_ln(x: f64) -> f64 {
    const LN_2: f64 = std::f64::consts::LN_2;
    const SQRT_2: f64 = std::f64::consts::SQRT_2;
    debug_assert!(x > 0.0 && x.is_finite());
    // x = m · 2^e with m in [1, 2), by the exponent bits; subnormals are scaled into the normal range first.
    let (mut bits, mut exponent) = (x.to_bits(), 0i64);
    if bits >> 52 == 0 {
        bits = (x * (1u64 << 54) as f64).to_bits();
        exponent -= 54;
    }
    exponent += ((bits >> 52) & 0x7ff) as i64 - 1023;
    let mut mantissa = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    // Centre the mantissa on 1 so the series argument stays small: m in [√2/2, √2).
    if mantissa >= SQRT_2 {
        mantissa *= 0.5;
        exponent += 1;
    }
    // ln m = 2·atanh(t), t = (m − 1)/(m + 1), |t| < 0.172: the odd series converges to 1e-17 by t²¹.
    let t = (mantissa - 1.0) / (mantissa + 1.0);
    let t2 = t * t;
    let mut term = t;
    let mut sum = 0.0;
    let mut denominator = 1.0;
    for _ in 0..11 {
        sum += term / denominator;
        term *= t2;
        denominator += 2.0;
    }
    2.0 * sum + exponent as f64 * LN_2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_values_match_the_pcg32_reference_demo() {
        // pcg32-demo from the PCG reference C implementation, seeded with (42, 54).
        let mut rng = Rng::with_stream(42, 54);
        let first: Vec<u32> = (0..6).map(|_| rng.next_u32()).collect();
        assert_eq!(first, [0xa15c02b7, 0x7b47f409, 0xba1d3330, 0x83d2f293, 0xbfa4784b, 0xcbed606e]);
    }

    #[test]
    fn uniform_and_normal_streams_are_pinned() {
        // Bit patterns recorded once; a change here means saved seeds no longer reproduce old results.
        let mut rng = Rng::new(2024);
        let uniforms: Vec<u32> = (0..3).map(|_| rng.uniform_f32().to_bits()).collect();
        let normals: Vec<u32> = (0..4).map(|_| rng.normal_f32().to_bits()).collect();
        assert_eq!(uniforms, [0x3f2e8bb5, 0x3ebbb3dc, 0x3f5c2c29]);
        assert_eq!(normals, [0xbf3c45a0, 0x3eaf4a67, 0xc0541707, 0x3fd14b0d]);
    }

    #[test]
    fn same_seed_same_stream_different_seed_different_stream() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let mut c = Rng::new(8);
        let mut xa = [0.0f32; 64];
        let mut xb = [0.0f32; 64];
        let mut xc = [0.0f32; 64];
        a.fill_normal(&mut xa);
        b.fill_normal(&mut xb);
        c.fill_normal(&mut xc);
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }

    #[test]
    fn uniform_moments_and_range() {
        let mut rng = Rng::new(1);
        let n = 200_000;
        let (mut sum, mut sum_sq) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let u = rng.uniform_f32();
            assert!((0.0..1.0).contains(&u));
            sum += f64::from(u);
            sum_sq += f64::from(u) * f64::from(u);
        }
        let mean = sum / n as f64;
        let variance = sum_sq / n as f64 - mean * mean;
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
        assert!((variance - 1.0 / 12.0).abs() < 0.002, "variance {variance}");
    }

    #[test]
    fn normal_moments() {
        let mut rng = Rng::new(3);
        let mut x = vec![0.0f32; 200_000];
        rng.fill_normal(&mut x);
        let n = x.len() as f64;
        let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let moment = |p: i32| x.iter().map(|&v| (f64::from(v) - mean).powi(p)).sum::<f64>() / n;
        let (variance, skew, kurtosis) = (moment(2), moment(3), moment(4));
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((variance - 1.0).abs() < 0.02, "variance {variance}");
        assert!(skew.abs() < 0.03, "third moment {skew}");
        assert!((kurtosis - 3.0).abs() < 0.1, "fourth moment {kurtosis}");
        assert!(x.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn below_stays_in_range_and_covers_it() {
        let mut rng = Rng::new(11);
        let mut seen = [0usize; 7];
        for _ in 0..7000 {
            let i = rng.below(7) as usize;
            assert!(i < 7);
            seen[i] += 1;
        }
        assert!(seen.iter().all(|&c| c > 800), "{seen:?}");
        assert_eq!(rng.below(0), 0);
    }

    #[test]
    fn portable_ln_matches_std_ln() {
        for &x in &[
            1e-300,
            5e-324,
            1e-10,
            0.1,
            0.5,
            std::f64::consts::FRAC_1_SQRT_2,
            1.0,
            std::f64::consts::SQRT_2,
            2.0,
            10.0,
            1e10,
            1e300,
        ] {
            let (ours, reference) = (portable_ln(x), f64::ln(x));
            assert!(
                (ours - reference).abs() <= 4.0 * f64::EPSILON * reference.abs().max(1.0),
                "ln({x}) = {ours}, std gives {reference}"
            );
        }
    }
}
