//! Monte Carlo sweeps: the distributions of random `--vary` keys and their reproducible
//! samples.
//!
//! A sample's value of a key is a function of the seed, the sample's index and the key's
//! name alone, never of the order in which runs are scheduled, of `--jobs`, of sharding or of
//! the other keys:
//!
//! 1. the ChaCha20 key is SHA-256 of the bytes `dh-sweep-sample-v1`, a zero byte, the seed
//!    as 8 little-endian bytes and the varied key's name in UTF-8;
//! 2. the ChaCha20 stream (the 64-bit nonce) is the sample index, the block counter starts
//!    at 0 (`rand_chacha`'s `ChaCha20Rng`, djb's original 64-bit counter layout);
//! 3. a 64-bit word `w` is the next two 32-bit output words, the first as the low half, and a
//!    unit number is `u = ((w >> 11) + 0.5) / 2^53`, in the open interval (0, 1);
//! 4. `uniform:LO:HI` is `LO + (HI - LO) u`; `loguniform:LO:HI` is
//!    `exp(ln LO + (ln HI - ln LO) u)`; `normal:MEAN:SD` is `MEAN + SD z` with the Box-Muller
//!    `z = sqrt(-2 ln u1) cos(2 pi u2)` of the first two unit numbers.
//!
//! `ln`, `exp` and `cos` are those of the `libm` crate (a pure-Rust port of musl's libm), not
//! the platform's, so the values are the same bits on every platform and stay so across dh
//! versions that keep the tag `v1`.

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::error::bad;
use crate::keys::split_key;

/// The tag of the sampling algorithm, part of every sample's ChaCha20 key.
pub const ALGORITHM: &str = "dh-sweep-sample-v1";

/// A distribution of a random `--vary` key.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "distribution", rename_all = "lowercase")]
pub enum Distribution {
    /// Uniform on [`low`, `high`].
    Uniform {
        /// Lower end.
        low: f64,
        /// Upper end.
        high: f64,
    },
    /// Normal (Gaussian).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        sd: f64,
    },
    /// Log-uniform on [`low`, `high`] (both > 0): uniform in the logarithm.
    #[serde(rename = "loguniform")]
    LogUniform {
        /// Lower end.
        low: f64,
        /// Upper end.
        high: f64,
    },
}

impl Distribution {
    /// A value in the middle of the distribution (the mean, or the geometric mean), to check
    /// that a key takes a real number before anything runs.
    pub fn centre(&self) -> f64 {
        match *self {
            Self::Uniform { low, high } => low + 0.5 * (high - low),
            Self::Normal { mean, .. } => mean,
            Self::LogUniform { low, high } => (low * high).sqrt(),
        }
    }

    /// The value of sample `index` for the key whose ChaCha20 key is `key`
    /// ([`sample_key`]).
    fn draw(&self, key: [u8; 32], index: u64) -> f64 {
        let mut rng = ChaCha20Rng::from_seed(key);
        rng.set_stream(index);
        let mut unit = || ((rng.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64);
        match *self {
            Self::Uniform { low, high } => low + (high - low) * unit(),
            Self::LogUniform { low, high } => {
                let (a, b) = (libm::log(low), libm::log(high));
                libm::exp(a + (b - a) * unit())
            }
            Self::Normal { mean, sd } => {
                let (u1, u2) = (unit(), unit());
                let z = (-2.0 * libm::log(u1)).sqrt() * libm::cos(std::f64::consts::TAU * u2);
                mean + sd * z
            }
        }
    }
}

/// The ChaCha20 key of the samples of `key` under `seed` (step 1 of the module's algorithm).
pub fn sample_key(seed: u64, key: &str) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(ALGORITHM.as_bytes());
    h.update([0u8]);
    h.update(seed.to_le_bytes());
    h.update(key.as_bytes());
    h.finalize().into()
}

/// A key varied at random: `KEY=uniform:LO:HI`, `KEY=normal:MEAN:SD` or
/// `KEY=loguniform:LO:HI`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RandomVary {
    /// The dotted key.
    pub key: String,
    /// Its distribution.
    #[serde(flatten)]
    pub distribution: Distribution,
}

/// The names of the distributions, as `--vary` takes them.
pub const DISTRIBUTIONS: [&str; 3] = ["uniform", "normal", "loguniform"];

impl RandomVary {
    /// Whether the values of the `--vary` text name a distribution (`KEY=NAME:...`).
    pub fn is_random(text: &str) -> bool {
        text.split_once('=').is_some_and(|(_, v)| {
            v.trim()
                .split_once(':')
                .is_some_and(|(name, _)| DISTRIBUTIONS.contains(&name.trim()))
        })
    }

    /// Parses `KEY=uniform:LO:HI`, `KEY=normal:MEAN:SD` or `KEY=loguniform:LO:HI`.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let err = |why: String| bad(format!("--vary `{text}`: {why}"));
        let (key, spec) = split_key("--vary", text, "KEY=DISTRIBUTION:A:B")?;
        let parts: Vec<&str> = spec.split(':').map(str::trim).collect();
        let (name, form) = match parts[0] {
            "uniform" => ("uniform", "uniform:LO:HI"),
            "normal" => ("normal", "normal:MEAN:SD"),
            "loguniform" => ("loguniform", "loguniform:LO:HI"),
            other => {
                return Err(err(format!(
                    "unknown distribution `{other}` (expected one of {})",
                    DISTRIBUTIONS.join(", ")
                )))
            }
        };
        if parts.len() != 3 {
            return Err(err(format!("expected {form}")));
        }
        let num = |i: usize| -> anyhow::Result<f64> {
            parts[i]
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(format!("`{}` is not a finite number ({form})", parts[i])))
        };
        let (a, b) = (num(1)?, num(2)?);
        let distribution = match name {
            "uniform" if a < b && (b - a).is_finite() => Distribution::Uniform { low: a, high: b },
            "uniform" if a < b => {
                return Err(err(
                    "HI - LO must be a finite number (every sample would be infinite) \
                     (uniform:LO:HI)"
                        .into(),
                ))
            }
            "uniform" => return Err(err("LO must be less than HI (uniform:LO:HI)".into())),
            "normal" if b > 0.0 => Distribution::Normal { mean: a, sd: b },
            "normal" => return Err(err("SD must be > 0 (normal:MEAN:SD)".into())),
            _ if a > 0.0 && a < b => Distribution::LogUniform { low: a, high: b },
            _ => {
                return Err(err(
                    "LO must be > 0 and less than HI (loguniform:LO:HI)".into()
                ))
            }
        };
        Ok(Self {
            key: key.to_owned(),
            distribution,
        })
    }

    /// The value of sample `index` under `seed`: a function of (seed, index, key) alone.
    /// May be infinite only for a normal whose MEAN and SD are near the largest `f64`.
    pub fn sample(&self, seed: u64, index: u64) -> f64 {
        self.distribution.draw(sample_key(seed, &self.key), index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_distributions_and_refuses_bad_ones() {
        let v = RandomVary::parse("plant.mass=normal:250:20").unwrap();
        assert_eq!(
            v.distribution,
            Distribution::Normal {
                mean: 250.0,
                sd: 20.0
            }
        );
        assert!(RandomVary::is_random("plant.mass= uniform:1:2"));
        assert!(!RandomVary::is_random("plant.mass=1:2:3"));
        assert!(!RandomVary::is_random("estimator.type=euler,heun"));
        for bad in [
            "x=uniform:2:1",
            "x=uniform:1:1",
            "x=normal:1:0",
            "x=normal:1:-1",
            "x=loguniform:0:1",
            "x=loguniform:-1:1",
            "x=uniform:1",
            "x=uniform:1:2:3",
            "x=uniform:a:2",
            "x=uniform:1:inf",
            // HI - LO overflows: every sample was infinite, each run failing alone.
            "x=uniform:-1e308:1e308",
            "x=gamma:1:2",
            "=uniform:1:2",
        ] {
            assert!(RandomVary::parse(bad).is_err(), "{bad}");
        }
        let json = serde_json::to_string(&v).unwrap();
        assert_eq!(
            json,
            r#"{"key":"plant.mass","distribution":"normal","mean":250.0,"sd":20.0}"#
        );
    }

    #[test]
    fn samples_depend_on_seed_index_and_key_only() {
        let u = RandomVary::parse("a=uniform:10:20").unwrap();
        let same = RandomVary::parse("a=uniform:10:20").unwrap();
        let other = RandomVary::parse("b=uniform:10:20").unwrap();
        let xs: Vec<f64> = (0..1000).map(|i| u.sample(7, i)).collect();
        assert!(xs.iter().all(|x| (10.0..=20.0).contains(x)));
        assert_eq!(xs[123], same.sample(7, 123));
        assert_ne!(xs[123], other.sample(7, 123));
        assert_ne!(xs[123], u.sample(8, 123));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 15.0).abs() < 0.3, "{mean}");
        // Pinned values: a change of the algorithm shows here (then bump ALGORITHM).
        // `dh-cli/tests/montecarlo_reference.py`, an implementation of the algorithm of
        // its own, prints the same.
        let n = RandomVary::parse("plant.mass=normal:250:25").unwrap();
        let l = RandomVary::parse("plant.bulk_modulus=loguniform:7e8:1.4e9").unwrap();
        let pinned = [
            u.sample(0, 0),
            u.sample(0, 1),
            u.sample(1, 0),
            n.sample(7, 0),
            n.sample(7, 41),
            l.sample(7, 3),
        ];
        assert_eq!(pinned, PINNED, "{pinned:?}");

        let n = RandomVary::parse("m=normal:0:1").unwrap();
        let zs: Vec<f64> = (0..4000).map(|i| n.sample(1, i)).collect();
        let m = zs.iter().sum::<f64>() / zs.len() as f64;
        let var = zs.iter().map(|z| (z - m) * (z - m)).sum::<f64>() / zs.len() as f64;
        assert!(m.abs() < 0.06 && (var - 1.0).abs() < 0.08, "{m} {var}");
        let l = RandomVary::parse("k=loguniform:1:10000").unwrap();
        let ls: Vec<f64> = (0..4000).map(|i| l.sample(1, i).log10()).collect();
        let below_100 = ls.iter().filter(|x| **x < 2.0).count() as f64 / ls.len() as f64;
        assert!((below_100 - 0.5).abs() < 0.04, "{below_100}");
        assert!(ls.iter().all(|x| (0.0..=4.0).contains(x)));
    }

    const PINNED: [f64; 6] = [
        14.386379088912673,
        15.53171084140564,
        17.560096536027928,
        266.8952276601205,
        287.82925616253607,
        854069741.0824105,
    ];
}
