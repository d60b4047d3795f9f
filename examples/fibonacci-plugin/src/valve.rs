//! A Fibonacci-coded DFCU: valve `i` has `F(i+2)` unit capacities (1, 2, 3, 5, 8, ...).

use dh::plugin::*;
use dh::valves::ValveSpec;

/// `count` valves of 1, 2, 3, 5, 8, ... times the unit valve. Many codes give the same
/// capacity (1 + 2 = 3); the openings offered to a controller are, for every reachable
/// capacity, the code with the fewest open valves (on a tie, the lowest code), so each
/// capacity appears once.
///
/// ```toml
/// type = "fib_fibonacci"
/// count = 5
/// [unit]
/// nominal_flow_l_per_min = 1.3
/// nominal_pressure_drop_mpa = 3.5
/// exponent = 0.53
/// choke_ratio = 0.3
/// delay = 0.0025
/// ramp = 0.001
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fibonacci {
    /// Number of valves (1 to 20).
    pub count: usize,
    /// The unit valve. Default: the paper's miniature valve.
    #[serde(default = "ValveSpec::paper")]
    pub unit: ValveSpec,
}

impl Fibonacci {
    /// The relative sizes 1, 2, 3, 5, ... of the valves.
    pub fn sizes(&self) -> Vec<f64> {
        let (mut a, mut b) = (1.0, 2.0);
        (0..self.count)
            .map(|_| {
                let s = a;
                (a, b) = (b, a + b);
                s
            })
            .collect()
    }
}

#[typetag::serde(name = "fib_fibonacci")]
impl Valve for Fibonacci {
    fn elements(&self) -> Result<Vec<ValveElement>> {
        if !(1..=20).contains(&self.count) {
            return Err(DhError::InvalidParameter {
                field: "count".to_owned(),
                value: self.count as f64,
                reason: "must lie in 1..=20".to_owned(),
            });
        }
        self.sizes()
            .into_iter()
            .map(|s| self.unit.element(s, s).within("unit"))
            .collect()
    }

    fn openings(&self) -> Result<Vec<u64>> {
        let sizes = self.sizes();
        let n = self.elements()?.len();
        // For each capacity, the code with the fewest open valves (then the lowest code).
        let mut best: std::collections::BTreeMap<u64, u64> = Default::default();
        for code in 0u64..(1 << n) {
            let capacity: f64 = (0..n)
                .filter(|i| code >> i & 1 == 1)
                .map(|i| sizes[i])
                .sum();
            let key = capacity as u64;
            let better = match best.get(&key) {
                None => true,
                Some(&c) => code.count_ones() < c.count_ones(),
            };
            if better {
                best.insert(key, code);
            }
        }
        Ok(best.into_values().collect())
    }
}
