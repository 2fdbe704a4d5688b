"""rand_chacha's ``ChaCha8Rng`` as the soap-rl envs seed it (``seed_from_u64``), so an env
ported here draws what the Rust env draws for the same seed.

``seed_from_u64`` expands the u64 with PCG32 into the 32-byte key (rand_core's default);
the generator is the 8-round ChaCha block function with a 64-bit block counter and stream 0,
its output the key stream as little-endian u32 words, two per u64.
"""

MASK32 = 0xFFFFFFFF
MASK64 = 0xFFFFFFFFFFFFFFFF
CONSTANTS = (0x61707865, 0x3320646E, 0x79622D32, 0x6B206574)  # "expand 32-byte k"


def _rotl(x, n):
    return ((x << n) | (x >> (32 - n))) & MASK32


def _quarter(s, a, b, c, d):
    s[a] = (s[a] + s[b]) & MASK32
    s[d] = _rotl(s[d] ^ s[a], 16)
    s[c] = (s[c] + s[d]) & MASK32
    s[b] = _rotl(s[b] ^ s[c], 12)
    s[a] = (s[a] + s[b]) & MASK32
    s[d] = _rotl(s[d] ^ s[a], 8)
    s[c] = (s[c] + s[d]) & MASK32
    s[b] = _rotl(s[b] ^ s[c], 7)


def _block(key, counter, rounds=8):
    init = list(CONSTANTS) + list(key) + [counter & MASK32, counter >> 32, 0, 0]
    s = init[:]
    for _ in range(rounds // 2):
        _quarter(s, 0, 4, 8, 12)
        _quarter(s, 1, 5, 9, 13)
        _quarter(s, 2, 6, 10, 14)
        _quarter(s, 3, 7, 11, 15)
        _quarter(s, 0, 5, 10, 15)
        _quarter(s, 1, 6, 11, 12)
        _quarter(s, 2, 7, 8, 13)
        _quarter(s, 3, 4, 9, 14)
    return [(x + y) & MASK32 for x, y in zip(s, init)]


def _pcg32_words(state, count):
    mul, inc = 6364136223846793005, 11634580027462260723
    words = []
    for _ in range(count):
        state = (state * mul + inc) & MASK64
        xorshifted = (((state >> 18) ^ state) >> 27) & MASK32
        rot = state >> 59
        words.append(((xorshifted >> rot) | (xorshifted << ((32 - rot) & 31))) & MASK32)
    return words


class ChaCha8Rng:
    """The generator ``ChaCha8Rng::seed_from_u64(seed)`` is in Rust."""

    def __init__(self, seed):
        self.key = _pcg32_words(seed & MASK64, 8)
        self.counter = 0
        self.words = []

    def next_u32(self):
        if not self.words:
            self.words = _block(self.key, self.counter)
            self.counter += 1
        return self.words.pop(0)

    def next_u64(self):
        lo = self.next_u32()
        return lo | (self.next_u32() << 32)

    def random_bool_half(self):
        """``rng.random_bool(0.5)``: a u64 below 2^63."""
        return self.next_u64() < (1 << 63)
