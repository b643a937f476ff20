//! The project's seeded random number generator.
//!
//! Seeds must mean the same thing in every tool and on every machine, so the generator is
//! written out here rather than taken from a crate whose stream may change between
//! versions: xoshiro256++ (Blackman & Vigna), its 256-bit state filled by SplitMix64 from
//! the 64-bit seed. Floats are the top 53 bits scaled by 2⁻⁵³; normals are Box–Muller.
//!
//! Independent uses of one seed (reset noise, random actions, random jitter) take separate
//! [`Stream`]s, so adding a draw to one never shifts another.

/// Named sub-streams of one seed. The discriminant is mixed into the seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Initial-state noise of a plant's reset.
    ResetNoise = 1,
    /// Random action sequences (`zo rollout --random-actions`, tests).
    Actions = 2,
    /// Random jitter baseline γ.
    Jitter = 3,
    /// Random observation-noise baseline δ.
    ObservationNoise = 4,
    /// Outer optimizers' proposals.
    Optimizer = 5,
    /// PGD's random starting points (`--pgd-start random`).
    PgdStart = 6,
    /// A robust search's shadow latencies.
    RobustLatency = 7,
    /// A robust search's shadow initial states.
    RobustState = 8,
    /// The measured-jitter threat's draws from a lateness trace.
    MeasuredJitter = 9,
}

/// xoshiro256++ generator.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for `seed`'s sub-stream `stream`.
    pub fn new(seed: u64, stream: Stream) -> Self {
        Self::from_raw_seed(seed ^ (stream as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93))
    }

    /// A generator filled by SplitMix64 from `seed` alone (no stream mixing).
    pub fn from_raw_seed(seed: u64) -> Self {
        let mut sm = seed;
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        Rng { s }
    }

    /// A generator for one numbered item of a stream (say partition p, candidate c), so work
    /// can be handed to any thread without changing what it draws.
    pub fn keyed(seed: u64, stream: Stream, keys: &[u64]) -> Self {
        let mut x = seed ^ (stream as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93);
        for &k in keys {
            let mut t = x ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            x = splitmix64(&mut t);
        }
        Self::from_raw_seed(x)
    }

    /// An integer uniform in 0..n (n > 0), by the multiply-shift method.
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "below(0)");
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform on [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on [low, high).
    pub fn uniform_in(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Standard normal by Box–Muller (one draw per call, two uniforms consumed).
    pub fn standard_normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln stays finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_matches_reference_vector() {
        // Reference output of the C xoshiro256++ with state {1, 2, 3, 4}.
        let mut rng = Rng { s: [1, 2, 3, 4] };
        let got: Vec<u64> = (0..4).map(|_| rng.next_u64()).collect();
        assert_eq!(got, vec![41943041, 58720359, 3588806011781223, 3591011842654386]);
    }

    /// Seeds are a contract (every record names its seed), so the whole derivation is
    /// pinned: stream mixing, keyed items, SplitMix64 filling, floats and Box–Muller. The
    /// expected values come from an independent Python transcription of the same
    /// definitions (the module doc), not from this code.
    #[test]
    fn seeds_streams_and_draws_match_the_golden_vectors() {
        let mut jitter = Rng::new(42, Stream::Jitter);
        let got: Vec<u64> = (0..3).map(|_| jitter.next_u64()).collect();
        assert_eq!(got, [0xa3f2_3ed5_7e9a_3234, 0xc4cb_6455_f3d0_68bf, 0xb241_3e52_e26a_d21e]);
        let mut item = Rng::keyed(7, Stream::Optimizer, &[3, 11]);
        assert_eq!([item.next_u64(), item.next_u64()], [0x3a64_cddb_6b2f_3ede, 0x2763_7ca0_a1c6_573a]);
        let mut reset = Rng::new(0, Stream::ResetNoise);
        let normals: Vec<u64> = (0..3).map(|_| reset.standard_normal().to_bits()).collect();
        assert_eq!(normals, [0x3feb_81b5_344d_a65e, 0xbfc2_96dd_faed_794b, 0x3fcb_a16a_b2ed_8d8e]);
        let mut actions = Rng::new(0, Stream::Actions);
        assert_eq!(
            [actions.uniform().to_bits(), actions.uniform().to_bits()],
            [0x3fe6_28da_a50b_2d29, 0x3fc5_df2e_d2f6_0f70]
        );
    }

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut r = Rng::new(7, Stream::ResetNoise);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut r = Rng::new(7, Stream::ResetNoise);
                move |_| r.next_u64()
            })
            .collect();
        let c: Vec<u64> = (0..4)
            .map({
                let mut r = Rng::new(7, Stream::Actions);
                move |_| r.next_u64()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn uniform_and_normal_moments() {
        let mut rng = Rng::new(0, Stream::Actions);
        let n = 200_000;
        let (mut su, mut sn, mut sn2) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let u = rng.uniform();
            assert!((0.0..1.0).contains(&u));
            su += u;
            let z = rng.standard_normal();
            sn += z;
            sn2 += z * z;
        }
        let n = n as f64;
        assert!((su / n - 0.5).abs() < 0.005);
        assert!((sn / n).abs() < 0.01);
        assert!((sn2 / n - 1.0).abs() < 0.01);
    }
}
