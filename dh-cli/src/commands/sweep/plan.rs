//! Planning a sweep: the whole grid's size, keys and values checked the same way in every shard,
//! the sweep's identity, and the runs of this shard.

use serde::Serialize;
use sha2::{Digest, Sha256};
use toml::Value;

use dh_core::trace::number;

use crate::error::bad;
use crate::keys::Assignment;
use crate::montecarlo::RandomVary;
use crate::scenario::{Resolved, Source};

use super::{grid, run_count, SweepSpec, Vary};

/// A sweep made ready to run: the whole grid validated, this shard's runs listed.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    /// The scenario document.
    pub source: Source,
    /// The scenario without the varied values (its name names the sweep).
    pub base: Resolved,
    /// What the sweep varies and the slice that runs here, checked; the seed is set (0 by
    /// default) exactly when there are samples.
    pub spec: SweepSpec,
    /// The overrides applied to every run.
    pub sets: Vec<Assignment>,
    /// The value indices of each grid combination, in grid order ([`grid`]).
    pub grid: Vec<Vec<usize>>,
    /// Runs of the whole sweep.
    pub total: usize,
    /// The sweep's identity ([`SweepFile::sweep_id`](super::SweepFile::sweep_id)).
    pub id: String,
    /// The runs to do here, in order.
    pub runs: Vec<PlannedRun>,
}

/// What the sweep identity hashes.
#[derive(Serialize)]
struct Identity<'a> {
    algorithm: &'static str,
    scenario: &'a str,
    document: String,
    vary: &'a [Vary],
    random: &'a [RandomVary],
    overrides: Vec<String>,
    samples: Option<usize>,
    seed: Option<u64>,
}

impl SweepPlan {
    /// A whole grid sweep of `vary` on the scenario `src` with `sets` (see [`build`](Self::build)).
    pub fn new(src: &Source, sets: &[Assignment], vary: Vec<Vary>) -> anyhow::Result<Self> {
        Self::build(
            src,
            sets,
            SweepSpec {
                vary,
                ..SweepSpec::default()
            },
        )
    }

    /// Checks the whole sweep before anything runs, the same way in every shard: a key
    /// varied twice, random keys without `--samples` (or the reverse), more than
    /// [`MAX_RUNS`](super::MAX_RUNS) runs in the whole sweep (by arithmetic), a random key that does not take
    /// a real number, and each value of each grid key, resolved and validated once with the
    /// other varied keys at the scenario's values ([`check_values`]; a value that does not
    /// fit is bad input). The combinations themselves are resolved when they run, in their
    /// shard: one whose values pass alone but not together is a row with its error. Keeps
    /// the runs of `spec.shard`.
    pub fn build(src: &Source, sets: &[Assignment], spec: SweepSpec) -> anyhow::Result<Self> {
        let SweepSpec {
            vary,
            random,
            samples,
            seed,
            shard,
        } = spec;
        let keys: Vec<&str> = vary
            .iter()
            .map(|v| v.key.as_str())
            .chain(random.iter().map(|r| r.key.as_str()))
            .collect();
        // The same key twice, or `valve.*.count` with `valve.pa.count` (both set PA's
        // count): the later one would win silently.
        for (i, k) in keys.iter().enumerate() {
            if let Some(o) = keys[..i].iter().find(|o| crate::keys::keys_overlap(o, k)) {
                return Err(bad(if o == k {
                    format!("--vary {k}: the key is varied twice")
                } else {
                    format!("--vary {k}: it sets a value that --vary {o} sets too")
                }));
            }
        }
        match (random.first(), samples) {
            (Some(r), None) => {
                return Err(bad(format!(
                    "--vary {}: a random value needs --samples N (and --seed S)",
                    r.key
                )))
            }
            (None, Some(_)) => {
                return Err(bad(
                    "--samples: no --vary key has a distribution (uniform:LO:HI, \
                     normal:MEAN:SD or loguniform:LO:HI)",
                ))
            }
            (_, Some(0)) => return Err(bad("--samples 0: a Monte Carlo sweep needs at least 1")),
            _ => {}
        }
        if seed.is_some() && samples.is_none() {
            return Err(bad(
                "--seed: only a Monte Carlo sweep (--samples N) has a seed",
            ));
        }
        let seed = samples.map(|_| seed.unwrap_or(0));
        let base = Resolved::from_source(src, sets)?;
        let per = samples.unwrap_or(1);
        // The size by arithmetic, before any combination is built.
        let total = run_count(&vary, per)?;
        let grid = grid(&vary)?;
        if !random.is_empty() {
            check_random_keys_take_reals(src, sets, &random)?;
        }
        check_values(src, sets, &vary)?;
        let runs = match shard {
            Some(s) => s.runs(total).collect::<Vec<_>>(),
            None => (0..total).collect(),
        }
        .into_iter()
        .map(|index| PlannedRun {
            index,
            combo: index / per,
            sample: samples.map(|_| index % per),
        })
        .collect();
        let document = base.to_text()?;
        let identity = Identity {
            algorithm: "dh-sweep-id-v1",
            scenario: &base.name,
            document,
            vary: &vary,
            random: &random,
            overrides: sets.iter().map(Assignment::display).collect(),
            samples,
            seed,
        };
        let digest = Sha256::digest(serde_json::to_vec(&identity)?);
        let id = digest[..8].iter().map(|b| format!("{b:02x}")).collect();
        Ok(Self {
            source: src.clone(),
            base,
            spec: SweepSpec {
                vary,
                random,
                samples,
                seed,
                shard,
            },
            sets: sets.to_vec(),
            grid,
            total,
            id,
            runs,
        })
    }
}

/// Checks that every random key takes a real number, at a value near the centre of its
/// distribution that is not a whole number (which an integer key would take): all at once,
/// and on a failure each alone, so that the message names only the keys at fault (all of
/// them if none fails alone).
fn check_random_keys_take_reals(
    src: &Source,
    sets: &[Assignment],
    random: &[RandomVary],
) -> anyhow::Result<()> {
    let assignment = |r: &RandomVary| {
        let c = r.distribution.centre();
        let x = if c.fract() == 0.0 { c + 0.5 } else { c };
        Assignment {
            key: r.key.clone(),
            raw: number::format(x),
            value: Value::Float(x),
        }
    };
    let with = |rs: &[&RandomVary]| {
        let mut all = sets.to_vec();
        all.extend(rs.iter().map(|r| assignment(r)));
        Resolved::unchecked(src, &all).map(drop)
    };
    let every: Vec<&RandomVary> = random.iter().collect();
    let Err(joint) = with(&every) else {
        return Ok(());
    };
    let mut at_fault = Vec::new();
    let mut first = None;
    for r in random {
        if let Err(e) = with(&[r]) {
            at_fault.push(r.key.as_str());
            first.get_or_insert(e);
        }
    }
    if at_fault.is_empty() {
        at_fault = every.iter().map(|r| r.key.as_str()).collect();
    }
    Err(first.unwrap_or(joint).context(format!(
        "--vary {}: a random key must take a real number",
        at_fault.join(", ")
    )))
}

/// One run of a plan: where it sits in the sweep. Its scenario is resolved (and validated)
/// when it runs, so that a combination or sample that fails validation is a row with its
/// error.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// Index in the whole sweep.
    pub index: usize,
    /// Index of its grid combination ([`SweepPlan::grid`]).
    pub combo: usize,
    /// Its sample index (Monte Carlo).
    pub sample: Option<usize>,
}

/// Each value of each grid key resolved and validated once, with `sets` and the other
/// varied keys at the scenario's values: a key the scenario does not have, a value of the
/// wrong type or one that fails validation alone is bad input, the same in every shard.
/// The work is the sum of the keys' value counts, not their product (a 1,000 x 100 grid is
/// 1,100 builds, not 100,000).
pub fn check_values(src: &Source, sets: &[Assignment], vary: &[Vary]) -> anyhow::Result<()> {
    for v in vary {
        for (raw, value) in v.raw.iter().zip(&v.values) {
            let mut all = sets.to_vec();
            all.push(Assignment {
                key: v.key.clone(),
                raw: raw.clone(),
                value: value.clone(),
            });
            Resolved::from_source(src, &all).map_err(|e| {
                e.context(format!(
                    "--vary {}={raw} (checked with the other varied keys at the scenario's \
                     values)",
                    v.key
                ))
            })?;
        }
    }
    Ok(())
}

/// `sets` and the grid values `idx` of `vary`, as overrides.
pub(super) fn with_grid(sets: &[Assignment], vary: &[Vary], idx: &[usize]) -> Vec<Assignment> {
    let mut all = sets.to_vec();
    for (v, &i) in vary.iter().zip(idx) {
        all.push(Assignment {
            key: v.key.clone(),
            raw: v.raw[i].clone(),
            value: v.values[i].clone(),
        });
    }
    all
}
