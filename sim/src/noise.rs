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
    pub fn uniform(&mut self) -> f64 {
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

/// Image sensor noise: Gaussian deviates of a given standard deviation, rounded to whole grey
/// levels, independent from pixel to pixel within a frame.
///
/// The deviates are drawn once (Box-Muller, 2²¹ of them, about 20 ms); each frame adds a
/// contiguous window of that sequence starting at a random offset, wrapping around. Adding a
/// contiguous slice vectorizes (about 0.1 ms per 1280x720 frame, where drawing a deviate per pixel
/// cost 1-3 ms). Two frames' windows almost never start at the same offset, so a pixel's values
/// in successive frames are independent draws; what two frames share is the same pattern
/// shifted, which nothing that reads one frame at a time can see.
#[derive(Debug, Clone)]
pub struct ImageNoise {
    rng: Noise,
    table: Vec<i8>,
}

/// Length of the precomputed sequence (larger than a 1280x720 frame).
const TABLE_LEN: usize = 1 << 21;

impl ImageNoise {
    /// Noise of standard deviation `std` grey levels (deviates beyond ±127 levels are clamped),
    /// seeded.
    pub fn new(std: f64, seed: u64) -> Self {
        let mut rng = Noise::new(seed ^ 0x1234_5678_9ABC_DEF0);
        let table = (0..TABLE_LEN)
            .map(|_| rng.gaussian(std).round().clamp(-127.0, 127.0) as i8)
            .collect();
        Self { rng, table }
    }

    /// Adds noise to every byte of `pixels`, saturating at 0 and 255.
    pub fn apply(&mut self, pixels: &mut [u8]) {
        let mut offset = (self.rng.next_u64() % TABLE_LEN as u64) as usize;
        let mut rest = pixels;
        while !rest.is_empty() {
            let n = rest.len().min(TABLE_LEN - offset);
            let (head, tail) = rest.split_at_mut(n);
            for (p, &d) in head.iter_mut().zip(&self.table[offset..offset + n]) {
                *p = (i16::from(*p) + i16::from(d)).clamp(0, 255) as u8;
            }
            rest = tail;
            offset = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_noise_has_the_requested_spread_and_differs_between_frames() {
        let mut noise = ImageNoise::new(3.0, 7);
        let mut a = vec![128u8; 200_000];
        let mut b = a.clone();
        noise.apply(&mut a);
        noise.apply(&mut b);
        let stats = |v: &[u8]| {
            let n = v.len() as f64;
            let mean = v.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
            let var = v
                .iter()
                .map(|&x| (f64::from(x) - mean).powi(2))
                .sum::<f64>()
                / n;
            (mean, var.sqrt())
        };
        let (mean, std) = stats(&a);
        // Rounding to whole levels adds 1/12 to the variance.
        let expected = (9.0f64 + 1.0 / 12.0).sqrt();
        assert!((mean - 128.0).abs() < 0.05, "mean {mean}");
        assert!((std - expected).abs() < 0.03, "std {std} vs {expected}");
        let same = a.iter().zip(&b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64;
        // Two independent draws agree on about 13 % of pixels at σ = 3, not on all of them.
        assert!(same < 0.2, "frames share {same} of their noise");
        // A frame larger than the sequence wraps around it.
        let mut big = vec![128u8; TABLE_LEN + TABLE_LEN / 2];
        noise.apply(&mut big);
        let (mean, std) = stats(&big);
        assert!((mean - 128.0).abs() < 0.05 && (std - expected).abs() < 0.03);
    }
}
