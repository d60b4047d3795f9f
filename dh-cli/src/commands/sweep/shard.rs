//! One slice of a sweep (`--shard K/N`) and a shard's part of `sweep.json`.

use serde::{Deserialize, Serialize};

use crate::ui::count;

use super::{parse_count, BadCount, MAX_RUNS};

/// The K-th of N deterministic slices of a sweep (`--shard K/N`): the runs whose index `i`
/// has `i mod N = K - 1`, so that every slice gets a share of every part of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, from 1.
    pub index: usize,
    /// N, at least 1.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// Parses `K/N` with 1 <= K <= N <= [`MAX_RUNS`] (more shards than a sweep may have
    /// runs would all but [`MAX_RUNS`] be empty).
    fn from_str(text: &str) -> Result<Self, String> {
        let form = "expected K/N, the K-th of N shards, 1 <= K <= N";
        let (k, n) = text.split_once('/').ok_or_else(|| form.to_owned())?;
        let limit = || format!("the {} runs a sweep may have", count(MAX_RUNS));
        let whole = |t: &str, what: &str, max: usize, of: &str| -> Result<usize, String> {
            parse_count(t, max).map_err(|e| match e {
                BadCount::TooLarge(n) => format!("{what} = {n} is more than {of} ({form})"),
                BadCount::NotDigits(n) => {
                    format!(
                        "{what} `{}`: write the whole number in digits: {n}",
                        t.trim()
                    )
                }
                BadCount::NotWhole => {
                    format!("{what} `{}` is not a whole number ({form})", t.trim())
                }
            })
        };
        // N first, so that K is compared with it; a K above the limit is more than any N.
        let n_count = whole(n, "N", MAX_RUNS, &limit())?;
        let index = whole(k, "K", MAX_RUNS, &format!("N = {}", count(n_count)))?;
        if index == 0 || n_count == 0 {
            return Err(format!("K and N start at 1 ({form})"));
        }
        if index > n_count {
            return Err(format!(
                "K = {} is more than N = {} ({form})",
                count(index),
                count(n_count)
            ));
        }
        Ok(Self {
            index,
            count: n_count,
        })
    }
}

impl Shard {
    /// Whether run `run` belongs to this shard.
    pub fn holds(&self, run: usize) -> bool {
        run % self.count == self.index - 1
    }

    /// The runs of this shard in a sweep of `total` runs, in order.
    pub fn runs(&self, total: usize) -> impl Iterator<Item = usize> {
        (self.index - 1..total).step_by(self.count)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A shard's part of `sweep.json`: K, N and the runs it holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardFile {
    /// K, from 1.
    pub index: usize,
    /// N.
    pub count: usize,
    /// The indices of its runs, in order.
    pub runs: Vec<usize>,
}
