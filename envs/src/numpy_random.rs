//! numpy's default generator as gymnasium seeds it: `PCG64(SeedSequence(seed))` and
//! `Generator.uniform`, reproduced bit for bit.
//!
//! Why: gymnasium's `reset(seed=s)` builds `np.random.Generator(PCG64(SeedSequence(s)))` and
//! CartPole draws its start state from it. Drawing from the same stream makes the native
//! `CartPole-v1` and the bridged `gym:CartPole-v1` (ARCHITECTURE.md, "The gymnasium bridge") produce the same
//! episodes, so the two are interchangeable down to the trained parameters.
//!
//! The algorithms, as numpy documents them:
//! - `SeedSequence(entropy)`: the integer is split into 32-bit words (least significant first,
//!   `[0]` for 0), hashed into a pool of 4 words and mixed; `generate_state(4, uint64)` hashes
//!   the pool cyclically into 8 words read as 4 little-endian u64s.
//! - `PCG64` (PCG XSL RR 128/64): `state = state·M + inc (mod 2¹²⁸)`, seeded from those words as
//!   `initstate = w0·2⁶⁴ + w1`, `inc = 2·(w2·2⁶⁴ + w3) + 1`; `next64` steps, then outputs
//!   `rotr((state_hi ⊕ state_lo), state >> 122)`.
//! - `next_double = (next64 >> 11) · 2⁻⁵³`; `uniform(low, high) = low + (high − low)·next_double`.
use serde::{Deserialize, Serialize};

/// PCG64's 128-bit LCG multiplier.
const PCG_MULT: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;
/// SeedSequence's pool size (`DEFAULT_POOL_SIZE`).
const POOL_SIZE: usize = 4;
const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
/// Half the width of a u32 word.
const XSHIFT: u32 = 16;

/// One numpy `Generator(PCG64)` stream; serialises as four u64 words so any serde format
/// (JSON included) restores it bit for bit.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "[u64; 4]", into = "[u64; 4]")]
pub struct NumpyPcg64 {
    state: u128,
    inc: u128,
}

impl From<[u64; 4]> for NumpyPcg64 {
    fn from(w: [u64; 4]) -> Self {
        Self {
            state: join(w[0], w[1]),
            inc: join(w[2], w[3]),
        }
    }
}

impl From<NumpyPcg64> for [u64; 4] {
    fn from(g: NumpyPcg64) -> Self {
        [
            (g.state >> 64) as u64,
            g.state as u64,
            (g.inc >> 64) as u64,
            g.inc as u64,
        ]
    }
}

fn join(hi: u64, lo: u64) -> u128 {
    (u128::from(hi) << 64) | u128::from(lo)
}

impl NumpyPcg64 {
    /// `np.random.PCG64(np.random.SeedSequence(seed))`, as `gymnasium.utils.seeding.np_random(seed)`.
    pub fn from_seed(seed: u64) -> Self {
        let w = seed_sequence_u64x4(seed);
        let (initstate, initseq) = (join(w[0], w[1]), join(w[2], w[3]));
        let mut g = Self {
            state: 0,
            inc: (initseq << 1) | 1,
        };
        g.step();
        g.state = g.state.wrapping_add(initstate);
        g.step();
        g
    }

    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// `bit_generator.random_raw()`: one 64-bit output.
    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let xored = ((self.state >> 64) as u64) ^ (self.state as u64);
        xored.rotate_right((self.state >> 122) as u32)
    }

    /// `Generator.random()`: uniform on [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `Generator.uniform(low, high)` for one value.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }
}

/// `SeedSequence(seed).generate_state(4, np.uint64)`.
fn seed_sequence_u64x4(seed: u64) -> [u64; 4] {
    let entropy: Vec<u32> = if seed >> 32 == 0 {
        vec![seed as u32]
    } else {
        vec![seed as u32, (seed >> 32) as u32]
    };
    let mut hash_const = INIT_A;
    let mut hashmix = |value: u32| {
        let mut v = value ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_A);
        v = v.wrapping_mul(hash_const);
        v ^ (v >> XSHIFT)
    };
    let mix = |x: u32, y: u32| {
        let r = MIX_MULT_L.wrapping_mul(x).wrapping_sub(MIX_MULT_R.wrapping_mul(y));
        r ^ (r >> XSHIFT)
    };
    let mut pool = [0u32; POOL_SIZE];
    for (i, slot) in pool.iter_mut().enumerate() {
        *slot = hashmix(entropy.get(i).copied().unwrap_or(0));
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let h = hashmix(pool[src]);
                pool[dst] = mix(pool[dst], h);
            }
        }
    }
    // Entropy beyond the pool (never for a u64 seed: at most 2 words) would be mixed in here.
    let mut hash_const = INIT_B;
    let mut words = [0u32; 2 * POOL_SIZE];
    for (i, word) in words.iter_mut().enumerate() {
        let mut v = pool[i % POOL_SIZE] ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_B);
        v = v.wrapping_mul(hash_const);
        *word = v ^ (v >> XSHIFT);
    }
    std::array::from_fn(|k| u64::from(words[2 * k]) | (u64::from(words[2 * k + 1]) << 32))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `np.random.PCG64(np.random.SeedSequence(s)).state`, its first two `random_raw()` and
    /// `Generator.uniform(-0.05, 0.05, size=2)`, as numpy 2.4 prints them for these seeds.
    #[test]
    fn matches_numpy_for_known_seeds() {
        /// (seed, state, inc, first two raw outputs, first two uniforms).
        type Case = (u64, u128, u128, [u64; 2], [f64; 2]);
        let cases: [Case; 3] = [
            (
                0,
                0x1aa1b5345996452d09585eb7a69561e3,
                0x418ddadb3af71a82588133bc447873a9,
                [0xa30febcfd9c2825f, 0x4510bdf882d9d721],
                [0.013696168732145436, -0.02302132862361297],
            ),
            (
                42,
                0xcea44f6798798f2aacbc7c9d68860ac8,
                0xfa505436c9a8416e66caf2e28d25abff,
                [0xc621fbcd16d92688, 0x705a5661a791ffc1],
                [0.027395604855596334, -0.006112156024794771],
            ),
            (
                (1 << 40) + 3,
                0x46b9e1f7d584d9b4b5ec56f67c9fed54,
                0xcf4ef350c4a7a5226b829e3da8ec123f,
                [0xc60e533fbbb0872c, 0xfef0825f71d66341],
                [0.027365608507142453, 0.049585738020126655],
            ),
        ];
        for (seed, state, inc, raw, uniform) in cases {
            let g = NumpyPcg64::from_seed(seed);
            assert_eq!((g.state, g.inc), (state, inc), "seed {seed}");
            let mut a = g.clone();
            assert_eq!([a.next_u64(), a.next_u64()], raw, "seed {seed}");
            let mut b = g;
            assert_eq!([b.uniform(-0.05, 0.05), b.uniform(-0.05, 0.05)], uniform, "seed {seed}");
        }
    }

    #[test]
    fn round_trips_through_json() {
        let mut g = NumpyPcg64::from_seed(7);
        g.next_u64();
        let back: NumpyPcg64 = serde_json::from_str(&serde_json::to_string(&g).unwrap()).unwrap();
        assert_eq!(back, g);
    }
}
