//! Per-frame seeds: `seed_frame = mix(mix(mix(mix(seed) ⊕ domain) ⊕ scene) ⊕ frame)`
//! with the SplitMix64 finaliser `mix` (Steele, Lea, Flood 2014).
//!
//! Every frame draws all its randomness from a `ChaCha8Rng` seeded with its own
//! `seed_frame`, so frames can be rendered in any order, on any number of
//! threads, and give the same bytes. The `domain` separates the stored `train`
//! and `test` splits from the on-the-fly training stream, so their random
//! streams never coincide (see [`SeedDomain`]).
//!
//! ```
//! use bipose_synth::seed::{frame_seed, SeedDomain};
//! let a = frame_seed(7, SeedDomain::Test, 1, 0);
//! assert_eq!(a, frame_seed(7, SeedDomain::Test, 1, 0));
//! assert_ne!(a, frame_seed(7, SeedDomain::Train, 1, 0));
//! assert_ne!(a, frame_seed(7, SeedDomain::Test, 1, 1));
//! ```

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Which random stream a frame belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SeedDomain {
    /// Frames written to `train/`.
    Train,
    /// Frames written to `test/`.
    Test,
    /// Frames rendered in memory during training ([`crate::render_training_sample`]).
    Online,
    /// Frames rendered by the examples and benchmarks.
    Bench,
}

impl SeedDomain {
    fn tag(self) -> u64 {
        match self {
            SeedDomain::Train => 0x7472_6169_6e00_0001,
            SeedDomain::Test => 0x7465_7374_0000_0002,
            SeedDomain::Online => 0x6f6e_6c69_6e65_0003,
            SeedDomain::Bench => 0x6265_6e63_6800_0004,
        }
    }
}

/// The SplitMix64 finaliser, a bijection on `u64` with good avalanche.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of frame `frame` of scene `scene` in `domain` for the dataset seed `seed`.
pub fn frame_seed(seed: u64, domain: SeedDomain, scene: u64, frame: u64) -> u64 {
    let mut h = mix64(seed);
    h = mix64(h ^ domain.tag());
    h = mix64(h ^ scene);
    mix64(h ^ frame)
}

/// The random generator of one frame.
pub fn frame_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A fast SplitMix64 stream for per-pixel noise, seeded from a frame's
/// generator: one 64-bit state, one multiply-xorshift finaliser per draw.
/// Deterministic for its seed, like the frame generator itself.
#[derive(Debug, Clone)]
pub struct PixelRng {
    state: u64,
}

impl PixelRng {
    /// A stream starting at `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }
}

impl PixelRng {
    /// An approximately standard-normal variate: the Irwin–Hall sum of four
    /// 16-bit uniforms of one draw, centred and scaled to unit variance
    /// (`(Σu − 2)·√3`, support ±2√3; exact mean and variance).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let x = rand::RngCore::next_u64(self);
        let s = (x & 0xFFFF) + ((x >> 16) & 0xFFFF) + ((x >> 32) & 0xFFFF) + (x >> 48);
        // Each uniform is (k + 0.5)/65536, so Σu = (s + 2)/65536.
        ((s as f64 + 2.0) * (1.0 / 65536.0) - 2.0) * 3f64.sqrt()
    }

    /// Two uniforms in `[0, 1)` from one draw (32 bits each).
    #[inline]
    pub fn two_uniforms(&mut self) -> (f64, f64) {
        let x = rand::RngCore::next_u64(self);
        let k = 1.0 / 4_294_967_296.0;
        ((x & 0xFFFF_FFFF) as f64 * k, (x >> 32) as f64 * k)
    }
}

impl rand::RngCore for PixelRng {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let v = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
}
