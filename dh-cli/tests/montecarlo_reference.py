#!/usr/bin/env python3
"""An implementation of dh's Monte Carlo sampling (tag dh-sweep-sample-v1, docs/cli.md)
of its own, from the standard library only: SHA-256 from hashlib, ChaCha20 written out.
It prints the values that the unit test `samples_depend_on_seed_index_and_key_only` in
dh-cli/src/montecarlo.rs pins, so the documented algorithm is the one dh runs:

    python3 dh-cli/tests/montecarlo_reference.py

Python's math.log/cos/exp are the platform's, dh's are libm's (musl's algorithms): the
uniform values agree bit for bit, the normal and log-uniform ones to within an ulp or so.
"""
import hashlib
import math
import struct

M = 0xFFFFFFFF


def rotl(x, n):
    return ((x << n) | (x >> (32 - n))) & M


def quarter(s, a, b, c, d):
    s[a] = (s[a] + s[b]) & M; s[d] = rotl(s[d] ^ s[a], 16)
    s[c] = (s[c] + s[d]) & M; s[b] = rotl(s[b] ^ s[c], 12)
    s[a] = (s[a] + s[b]) & M; s[d] = rotl(s[d] ^ s[a], 8)
    s[c] = (s[c] + s[d]) & M; s[b] = rotl(s[b] ^ s[c], 7)


def chacha20_block(key, counter, stream):
    """djb's ChaCha20: 64-bit block counter (words 12-13), 64-bit stream (words 14-15)."""
    state = [0x61707865, 0x3320646E, 0x79622D32, 0x6B206574]
    state += list(struct.unpack("<8I", key))
    state += [counter & M, counter >> 32, stream & M, stream >> 32]
    w = state[:]
    for _ in range(10):
        quarter(w, 0, 4, 8, 12); quarter(w, 1, 5, 9, 13)
        quarter(w, 2, 6, 10, 14); quarter(w, 3, 7, 11, 15)
        quarter(w, 0, 5, 10, 15); quarter(w, 1, 6, 11, 12)
        quarter(w, 2, 7, 8, 13); quarter(w, 3, 4, 9, 14)
    return [(a + b) & M for a, b in zip(w, state)]


def units(seed, index, key, n):
    """The first n unit numbers of sample `index` of `key` under `seed`."""
    k = hashlib.sha256(b"dh-sweep-sample-v1\0" + struct.pack("<Q", seed) + key.encode()).digest()
    words = chacha20_block(k, 0, index)  # 16 words: enough for 8 unit numbers
    out = []
    for i in range(n):
        w = words[2 * i] | (words[2 * i + 1] << 32)
        out.append(((w >> 11) + 0.5) / 2.0**53)
    return out


def uniform(seed, index, key, lo, hi):
    (u,) = units(seed, index, key, 1)
    return lo + (hi - lo) * u


def normal(seed, index, key, mean, sd):
    u1, u2 = units(seed, index, key, 2)
    return mean + sd * (math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2))


def loguniform(seed, index, key, lo, hi):
    (u,) = units(seed, index, key, 1)
    a, b = math.log(lo), math.log(hi)
    return math.exp(a + (b - a) * u)


if __name__ == "__main__":
    for v in [
        uniform(0, 0, "a", 10.0, 20.0),
        uniform(0, 1, "a", 10.0, 20.0),
        uniform(1, 0, "a", 10.0, 20.0),
        normal(7, 0, "plant.mass", 250.0, 25.0),
        normal(7, 41, "plant.mass", 250.0, 25.0),
        loguniform(7, 3, "plant.bulk_modulus", 7e8, 1.4e9),
    ]:
        print(repr(v))
