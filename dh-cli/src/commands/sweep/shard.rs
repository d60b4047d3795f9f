//! One slice of a sweep (`--shard K/N`) and a shard's part of `sweep.json`.

use serde::{Deserialize, Serialize};

use super::MAX_RUNS;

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

    /// Parses `K/N` with 1 <= K <= N <= [`MAX_RUNS`].
    fn from_str(text: &str) -> Result<Self, String> {
        let form = "expected K/N, the K-th of N shards, 1 <= K <= N";
        let (k, n) = text.split_once('/').ok_or_else(|| form.to_owned())?;
        let whole = |t: &str, what: &str| -> Result<usize, String> {
            t.trim()
                .parse::<usize>()
                .map_err(|_| format!("{what} `{}` is not a whole number ({form})", t.trim()))
        };
        let (index, count) = (whole(k, "K")?, whole(n, "N")?);
        if index == 0 || count == 0 {
            return Err(format!("K and N start at 1 ({form})"));
        }
        if index > count {
            return Err(format!(
                "K = {} is more than N = {} ({form})",
                crate::ui::count(index),
                crate::ui::count(count)
            ));
        }
        if count > MAX_RUNS {
            return Err(format!(
                "N = {} is more than the {} runs a sweep may have",
                crate::ui::count(count),
                crate::ui::count(MAX_RUNS)
            ));
        }
        Ok(Self { index, count })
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
