//! A small seeded noise source (SplitMix64 and Box-Muller), so runs are reproducible.

/// Seeded pseudo-random numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Noise {
    state: u64,
}

impl Noise {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// A normal deviate with standard deviation `std` (0 when `std` is 0, without drawing).
    pub fn gaussian(&mut self, std: f64) -> f64 {
        if std == 0.0 {
            return 0.0;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        std * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Gaussian image noise: a table of deviates indexed by random bits (four pixels per draw), so a
/// 1280x720 frame costs about a millisecond. Values are rounded to whole grey levels.
#[derive(Debug, Clone)]
pub struct ImageNoise {
    rng: Noise,
    table: Vec<i16>,
}

impl ImageNoise {
    /// Noise of standard deviation `std` grey levels, seeded.
    pub fn new(std: f64, seed: u64) -> Self {
        let mut rng = Noise::new(seed ^ 0x1234_5678_9ABC_DEF0);
        let table = (0..1 << 16)
            .map(|_| rng.gaussian(std).round().clamp(-255.0, 255.0) as i16)
            .collect();
        Self { rng, table }
    }

    /// Adds noise to every byte of `pixels`, saturating at 0 and 255.
    pub fn apply(&mut self, pixels: &mut [u8]) {
        for chunk in pixels.chunks_mut(4) {
            let bits = self.rng.next_u64();
            for (i, p) in chunk.iter_mut().enumerate() {
                let n = self.table[((bits >> (16 * i)) & 0xFFFF) as usize];
                *p = (i16::from(*p) + n).clamp(0, 255) as u8;
            }
        }
    }
}
