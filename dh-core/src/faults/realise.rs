//! How a DFCU's openings are realised by its physical valves: the paper assignment re-coded
//! around faults, and the circulating assignment (see the [module](super)).

use super::DfcuConditions;
use crate::reserved::Reserved;
use crate::valve::DfcuTable;

/// The size `b^T u` given to an opening that the valves realise exactly as an earlier
/// opening of the table (its code is the same once faulty valves are replaced): so large
/// that no search keeps or chooses it (1e6 valves: 1e10 Pa in eq 7 and 2e6 N in eq 8 at
/// the paper's weights), finite so that the searches' bounds stay usable.
pub const DUPLICATE_SIZE: f64 = 1e6;

/// One set of interchangeable valves under the circulating assignment: its members are
/// `members[offset..offset + len]`; the open ones are the `open` members from `start` on,
/// cyclically.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ring {
    offset: usize,
    len: usize,
    start: usize,
    open: usize,
    mask: u64,
}

impl Ring {
    /// Where the open run starts when `m` of its valves are to be open next: closing some
    /// closes the first ones of the run (its start moves on by as many); opening from all
    /// closed starts one valve further on, so that the runs of open valves do not keep the
    /// same boundaries (neighbours are told apart).
    #[inline]
    fn start_for(&self, m: usize) -> usize {
        if m < self.open {
            (self.start + self.open - m) % self.len
        } else if self.open == 0 && m > 0 {
            (self.start + 1) % self.len
        } else {
            self.start
        }
    }

    /// The valve bits of the `m` members open from `start` on, cyclically.
    #[inline]
    fn open_bits(&self, members: &[usize], start: usize, m: usize) -> u64 {
        let mut code = 0;
        for k in 0..m {
            code |= 1 << members[self.offset + (start + k) % self.len];
        }
        code
    }
}

/// How the openings of one DFCU are realised by its physical valves: the paper assignment
/// re-coded around the known faults, optionally circulating (see the [module](super)).
///
/// Built once per DFCU ([`new`](Self::new), which allocates);
/// [`set_conditions`](Self::set_conditions) and [`realise`](Self::realise) do not allocate.
#[derive(Debug, Clone, PartialEq)]
pub struct DfcuRealisation {
    /// Nominal codes of the openings.
    codes: Vec<u64>,
    /// Realised code of each opening under the paper assignment with the present faults.
    realised: Vec<u64>,
    /// Scratch for finding openings realised alike: (realised code, opening).
    order: Reserved<(u64, usize)>,
    /// Valves with identical descriptions, as masks (one per valve: the mask of its set).
    identical: Vec<u64>,
    /// Flow class index of each valve in the table's classes.
    class_of: Vec<usize>,
    conditions: DfcuConditions,
    usable: u64,
    /// The circulating assignment: on, its rings, their members, and the mask of every
    /// valve in a ring.
    rotate: bool,
    rings: Reserved<Ring>,
    members: Reserved<usize>,
    ring_mask: u64,
    /// The last code realised (the valves commanded open now).
    last: u64,
}

impl DfcuRealisation {
    /// The realisation of `table`'s openings: every valve healthy, the paper assignment.
    pub fn new(table: &DfcuTable) -> Self {
        let n = table.elements.len();
        let identical = (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| table.elements[j] == table.elements[i])
                    .fold(0u64, |m, j| m | 1 << j)
            })
            .collect();
        let class_of = table
            .elements
            .iter()
            .map(|e| {
                table
                    .classes
                    .iter()
                    .position(|c| *c == e.class)
                    .unwrap_or(0)
            })
            .collect();
        let mut r = Self {
            codes: table.codes.clone(),
            realised: table.codes.clone(),
            order: Reserved::with_capacity(table.codes.len()),
            identical,
            class_of,
            conditions: DfcuConditions::default(),
            usable: all_valves(n),
            rotate: false,
            rings: Reserved::with_capacity(n),
            members: Reserved::with_capacity(n),
            ring_mask: 0,
            last: 0,
        };
        r.build_rings();
        r
    }

    /// The present conditions.
    pub fn conditions(&self) -> &DfcuConditions {
        &self.conditions
    }

    /// Takes `conditions` and rewrites `table` (the table this realisation was built from,
    /// with its nominal codes) in place: each opening's summed coefficients and size are
    /// those of the valves that realise it, plus the flow of every valve that flows when
    /// closed. With every valve healthy the table is bit for bit the one
    /// [`DfcuTable::build`] made. Does not allocate.
    pub fn set_conditions(&mut self, table: &mut DfcuTable, conditions: &DfcuConditions) {
        let n = table.elements.len();
        self.conditions = *conditions;
        self.usable = (0..n)
            .filter(|&i| conditions.valves[i].usable)
            .fold(0u64, |m, i| m | 1 << i);
        let nc = table.classes.len();
        for j in 0..self.codes.len() {
            let code = self.paper_code(self.codes[j]);
            self.realised[j] = code;
            let row = &mut table.coefficients[j * nc..(j + 1) * nc];
            row.fill(0.0);
            let mut size = 0.0;
            for (i, e) in table.elements.iter().enumerate() {
                let c = &conditions.valves[i];
                if code >> i & 1 == 1 {
                    row[self.class_of[i]] += e.flow_coefficient * c.open_flow;
                    size += e.size;
                } else if c.closed_flow != 0.0 {
                    row[self.class_of[i]] += e.flow_coefficient * c.closed_flow;
                }
            }
            table.sizes[j] = size;
        }
        // An opening realised by the same valves as an earlier one is the same candidate
        // twice: it keeps its place in the table, with a size no search chooses.
        self.order.clear();
        self.order
            .extend(self.realised.iter().copied().zip(0..self.codes.len()));
        self.order.sort_unstable();
        for w in 1..self.order.len() {
            if self.order[w].0 == self.order[w - 1].0 {
                table.sizes[self.order[w].1] = DUPLICATE_SIZE;
            }
        }
        self.build_rings();
    }

    /// Turns the circulating assignment on or off (it starts from the valves open now).
    pub fn set_rotation(&mut self, on: bool) {
        self.rotate = on;
        self.build_rings();
    }

    /// Whether the circulating assignment is on.
    pub fn rotation(&self) -> bool {
        self.rotate
    }

    /// The code of opening `j` under the paper assignment with the present faults.
    pub fn paper(&self, j: usize) -> u64 {
        self.realised[j]
    }

    /// The code that [`realise`](Self::realise)`(j)` would return now (the valves that
    /// would realise opening `j` if it were commanded next), without advancing the rings:
    /// [`paper`](Self::paper)`(j)` unless the circulating assignment is on. Does not
    /// allocate.
    #[inline]
    pub fn peek(&self, j: usize) -> u64 {
        let paper = self.realised[j];
        if !self.rotate || self.rings.is_empty() {
            return paper;
        }
        let mut code = paper & !self.ring_mask;
        for ring in self.rings.iter() {
            let m = (paper & ring.mask).count_ones() as usize;
            code |= ring.open_bits(&self.members, ring.start_for(m), m);
        }
        code
    }

    /// The code that realises opening `j` now: the paper assignment's, circulated when the
    /// circulating assignment is on (then it also advances the rings). Does not allocate.
    #[inline]
    pub fn realise(&mut self, j: usize) -> u64 {
        let paper = self.realised[j];
        if !self.rotate || self.rings.is_empty() {
            self.last = paper;
            return paper;
        }
        let mut code = paper & !self.ring_mask;
        for ring in self.rings.iter_mut() {
            let m = (paper & ring.mask).count_ones() as usize;
            ring.start = ring.start_for(m);
            ring.open = m;
            code |= ring.open_bits(&self.members, ring.start, m);
        }
        self.last = code;
        code
    }

    /// How many valves commanding opening `j` now would switch from `previous` (the valves
    /// commanded open now): the valves outside the rings whose state its paper code
    /// changes, plus, for each ring of the circulating assignment, the difference of its
    /// open counts (the ring chooses which valves move, and moves only that many). What
    /// [`realise`](Self::realise)`(j)` would switch, counted without advancing the rings;
    /// the switching penalty's count (`switch_weight`). Does not allocate.
    #[inline]
    pub fn switches(&self, j: usize, previous: u64) -> u32 {
        let paper = self.realised[j];
        if !self.rotate || self.rings.is_empty() {
            return (paper ^ previous).count_ones();
        }
        let mut n = ((paper ^ previous) & !self.ring_mask).count_ones();
        for ring in self.rings.iter() {
            let after = (paper & ring.mask).count_ones();
            n += after.abs_diff((previous & ring.mask).count_ones());
        }
        n
    }

    /// The paper code of nominal `code` under the present conditions.
    fn paper_code(&self, code: u64) -> u64 {
        let mut r = code & self.usable;
        let mut missing = code & !self.usable;
        while missing != 0 {
            let i = missing.trailing_zeros() as usize;
            missing &= missing - 1;
            let spare = self.identical[i] & self.usable & !code & !r;
            if spare != 0 {
                r |= 1 << spare.trailing_zeros();
            }
        }
        r
    }

    /// The rings of the circulating assignment: sets of at least two identical, usable
    /// valves in the same condition; the valves open now come first, so the rings start
    /// from the present state.
    fn build_rings(&mut self) {
        self.rings.clear();
        self.members.clear();
        self.ring_mask = 0;
        let n = self.identical.len();
        let mut seen = 0u64;
        for i in 0..n {
            if seen >> i & 1 == 1 || self.usable >> i & 1 == 0 {
                continue;
            }
            let cond = self.conditions.valves[i];
            let mask = (0..n)
                .filter(|&j| {
                    self.identical[i] >> j & 1 == 1
                        && self.usable >> j & 1 == 1
                        && self.conditions.valves[j] == cond
                })
                .fold(0u64, |m, j| m | 1 << j);
            seen |= mask;
            let len = mask.count_ones() as usize;
            if len < 2 {
                continue;
            }
            let offset = self.members.len();
            let open_now = mask & self.last;
            for j in 0..n {
                if open_now >> j & 1 == 1 {
                    self.members.push(j);
                }
            }
            for j in 0..n {
                if mask >> j & 1 == 1 && open_now >> j & 1 == 0 {
                    self.members.push(j);
                }
            }
            self.rings.push(Ring {
                offset,
                len,
                start: 0,
                open: open_now.count_ones() as usize,
                mask,
            });
            self.ring_mask |= mask;
        }
    }
}

fn all_valves(n: usize) -> u64 {
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}
