"""Seeded random samples indexed by time: one generator per sample, and the sample index.

Every random draw of a run is a pure function of the scenario seed and an integer key, through its
own PCG64 generator seeded by ``numpy.random.SeedSequence(entropy)``: samples can be drawn in any
order (and redrawn after a context is reset) and the same seed gives the same run bit for bit.

Entropy layouts in use (distinct, so no two streams share a generator):
  - ocean-current noise sample k (``auv_drake.blocks.current.noise_sample``): ``[seed, int(k < 0), |k|]``;
    the second entry is 0 or 1.
  - sensor noise and dropouts (``auv_drake.blocks.velocity_sensor``): ``[seed, stream, k]`` with the sensors'
    stream numbers (101 and up); the pose sensors (``auv_drake.blocks.pose_sensor``) use
    ``[seed, stream, block]``, one generator per block of samples.
The initial network weights use ``numpy.random.default_rng(seed)`` (``auv_drake.model.network``).

``first_standard_normals`` draws the first standard normal of many such generators at once, bit
for bit (a batch of N vehicles needs N times the current's samples; ``auv_drake.blocks.current``);
``seeded_generators`` gives the seeded generators themselves, for blocks of draws (the batch pose
sensors of N vehicles, ``auv_drake.blocks.pose_sensor``).
"""

import math

import numpy as np

# numpy's SeedSequence constants (numpy/random/bit_generator.pyx) and PCG64's multiplier
# (numpy/random/src/pcg64/pcg64.h), for first_standard_normals.
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_MULT_L, _MIX_MULT_R, _XSHIFT, _MASK32 = 0xCA01F9DD, 0x4973F715, 16, 0xFFFFFFFF
_PCG64_MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341
_MASK128 = (1 << 128) - 1


def seeded_generator(*entropy: int) -> np.random.Generator:
    """A PCG64 generator seeded by ``SeedSequence([entropy...])`` (non-negative integers)."""
    return np.random.Generator(np.random.PCG64(
        np.random.SeedSequence([int(value) for value in entropy])))


def sample_index(time: float, period: float) -> int:
    """Index k of the sample held at ``time``: floor(t / period), robust to the rounding of
    k * period (a time a hair below k * period still counts as sample k)."""
    return int(math.floor(time / period + 1e-6))


def _seed_sequence_states(words: np.ndarray) -> np.ndarray:
    """``SeedSequence(row).generate_state(4, np.uint64)`` for each row of ``words`` (n, w), each
    row the uint32 words of the entropy (w <= 4, no spawn key), vectorised over the rows: numpy's
    hash mixing (``bit_generator.pyx``) on uint32 arrays; its constants do not depend on the
    data, so they advance as Python ints."""
    count, width = words.shape
    hash_constant = _INIT_A

    def hashmix(value):
        nonlocal hash_constant
        value = value ^ np.uint32(hash_constant)
        hash_constant = (hash_constant * _MULT_A) & _MASK32
        value = value * np.uint32(hash_constant)
        return value ^ (value >> np.uint32(_XSHIFT))

    def mix(x, y):
        result = np.uint32(_MIX_MULT_L) * x - np.uint32(_MIX_MULT_R) * y
        return result ^ (result >> np.uint32(_XSHIFT))

    with np.errstate(over="ignore"):
        pool = [hashmix(words[:, i] if i < width else np.zeros(count, np.uint32))
                for i in range(4)]
        for source in range(4):
            for target in range(4):
                if source != target:
                    pool[target] = mix(pool[target], hashmix(pool[source]))
        hash_constant = _INIT_B
        state = []
        for i in range(8):
            value = pool[i % 4] ^ np.uint32(hash_constant)
            hash_constant = (hash_constant * _MULT_B) & _MASK32
            value = value * np.uint32(hash_constant)
            state.append(value ^ (value >> np.uint32(_XSHIFT)))
    return np.ascontiguousarray(np.stack(state, axis=1)).view("<u8")


def seeded_generators(entropy_rows):
    """For each row of ``entropy_rows`` (n, w <= 4) of integers in [0, 2^32), in order: a
    generator in the state of ``seeded_generator(*row)``, bit for bit, without building n
    SeedSequences: their states are mixed vectorised, and one PCG64 is set to each seeded state in
    turn (its 128-bit seeding, ``pcg64_set_seed``, in Python ints). The SAME Generator object is
    yielded each time, re-seeded: draw from it before taking the next."""
    rows = np.asarray(entropy_rows, dtype=np.int64)
    rows = rows.reshape(len(rows), -1) if rows.ndim else rows.reshape(1, 1)
    if rows.size and (rows.min() < 0 or rows.max() > _MASK32):
        raise ValueError("seeded_generators: entropy entries must be in [0, 2^32)")
    # A non-negative integer below 2^32 is one uint32 word (0 too), as SeedSequence assembles it.
    states = _seed_sequence_states(rows.astype(np.uint32))
    bit_generator = np.random.PCG64(0)
    generator = np.random.Generator(bit_generator)
    for w0, w1, w2, w3 in states.tolist():
        seed = (w0 << 64) | w1
        increment = (((w2 << 64) | w3) << 1 | 1) & _MASK128
        state = ((increment + seed) * _PCG64_MULTIPLIER + increment) & _MASK128
        bit_generator.state = {"bit_generator": "PCG64",
                               "state": {"state": state, "inc": increment},
                               "has_uint32": 0, "uinteger": 0}
        yield generator


def first_standard_normals(entropy_rows) -> np.ndarray:
    """``seeded_generator(*row).standard_normal()`` for each row of ``entropy_rows`` (n, 3) of
    integers in [0, 2^32), bit for bit (``seeded_generators``: numpy's own ziggurat on each
    seeded state)."""
    rows = np.asarray(entropy_rows, dtype=np.int64).reshape(-1, 3)
    if rows.size and (rows.min() < 0 or rows.max() > _MASK32):
        raise ValueError("first_standard_normals: entropy entries must be in [0, 2^32)")
    normals = np.empty(len(rows))
    for index, generator in enumerate(seeded_generators(rows)):
        normals[index] = generator.standard_normal()
    return normals
