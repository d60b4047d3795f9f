//! Valve dynamics of a four-way valve: a delay after each command change, then a linear
//! opening or closing motion, per valve.
//!
//! ## Model
//!
//! Every on/off valve `i` of every path has its own `delay` and `ramp` (a layout may mix
//! timings). When the command of its path changes at time `t_c`, valve `i` keeps doing what
//! it did until `t_c + delay_i`; then it moves linearly from its present opening `s_i`
//! toward the newly commanded state (0 closed, 1 open) at the rate `1 / ramp_i`, so a full
//! stroke lasts `ramp_i` (`ramp_i = 0`: it jumps). A command that reaches a valve while it
//! is still moving reverses it from where it is. Commands may arrive faster than the
//! delay: each path keeps a queue of `(time, code)` and every valve takes the queued codes
//! in order, each at its own `time + delay_i`.
//!
//! A command is a bit mask per path; bit `i` is valve `i` of the path's
//! [`DfcuTable::elements`]. Bits beyond the path's valves are ignored.
//!
//! ## Use by an integrator
//!
//! [`ValveDynamics::settle`] applies everything due up to a time `t` and starts a
//! *segment* there. Until [`ValveDynamics::next_break`] (the next instant any valve starts
//! or ends a motion) every opening is linear in time, so the summed coefficient of each
//! flow class of each path is `base + slope (t - t_segment)`, and
//! [`ValveDynamics::flow`] evaluates the flow law once per class per path, never per valve.
//! An integrator that ends its steps at the break points integrates the valve motions
//! without any switching error.
//!
//! ```
//! use dh_core::{build_tables, Path, PerPath};
//! use dh_valves::{dynamics::ValveDynamics, paper_equal_4x16};
//!
//! let tables = build_tables(&paper_equal_4x16()).unwrap();
//! let mut valves = ValveDynamics::new(&tables);
//! // Open 4 valves of PA at t = 0; the paper valves wait 2.5 ms, then open in 1 ms.
//! valves.command(0.0, &PerPath { pa: 0b1111, at: 0, pb: 0, bt: 0 });
//! valves.settle(0.0);
//! assert_eq!(valves.next_break(), 2.5e-3);
//! valves.settle(3.0e-3);
//! assert!((valves.opening(Path::PA, 3.0e-3) - 0.5 * 4.0 / 16.0).abs() < 1e-12);
//! assert!((valves.next_break() - 3.5e-3).abs() < 1e-15);
//! ```
//!
//! ## Reference
//! Linjama, Huova, Huhtala (2016), section 3.1: 2.5 ms delay, then a 1 ms linear motion. How
//! a delay applies to overlapping commands, and that flow follows the opening linearly, are
//! our readings (`docs/model.md`, R10, R11).

use std::collections::VecDeque;

use dh_core::{
    DfcuTable, FastPower, FaultKind, FlowClass, FlowLaw, Path, PerPath, ValveCommand, ValveFault,
};

/// Instants closer than this (s) are treated as one: a command due within it of a
/// settling time is applied at that time, and a motion ending within it has ended.
pub const TIME_EPSILON: f64 = 1e-12;

/// How many pending commands a path preallocates room for (commands every 4 ms with a
/// 2.5 ms delay keep one or two pending).
const QUEUE_CAPACITY: usize = 16;

/// One queued command of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    /// Sequence number within the path (1, 2, ...).
    seq: u64,
    /// Time the command was issued (s).
    time: f64,
    /// The opening code.
    code: u64,
}

/// The motion state of one valve: it left opening `s0` at `t0` toward `target`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Track {
    /// Flow coefficient `K_i`.
    coefficient: f64,
    /// Index of the valve's class in the path's class list.
    class: usize,
    /// Delay (s).
    delay: f64,
    /// Full-stroke duration (s).
    ramp: f64,
    /// Opening at `t0` (0 ... 1).
    s0: f64,
    /// Start of the present motion (s).
    t0: f64,
    /// Commanded state, 0.0 or 1.0.
    target: f64,
    /// Sequence number of the last queued command this valve has taken.
    applied: u64,
    /// A stuck valve's state (`true` open) whatever is commanded; `None`: it follows.
    stuck: Option<bool>,
    /// The healthy coefficient and delay (faults scale them).
    nominal_coefficient: f64,
    nominal_delay: f64,
}

impl Track {
    fn closed(e: &dh_core::ValveElement, class: usize) -> Self {
        Self {
            coefficient: e.flow_coefficient,
            class,
            delay: e.delay,
            ramp: e.ramp,
            s0: 0.0,
            t0: 0.0,
            target: 0.0,
            applied: 0,
            stuck: None,
            nominal_coefficient: e.flow_coefficient,
            nominal_delay: e.delay,
        }
    }

    /// Whether valve `i` (this one) goes open under `code`: its bit, unless it is stuck.
    #[inline]
    fn wants(&self, code: u64, i: usize) -> bool {
        self.stuck.unwrap_or(code >> i & 1 == 1)
    }

    fn moving(&self) -> bool {
        self.s0 != self.target
    }

    /// The instant the present motion ends (only meaningful while moving).
    fn motion_end(&self) -> f64 {
        self.t0 + (self.target - self.s0).abs() * self.ramp
    }

    /// Opening at `t >= t0`.
    fn opening(&self, t: f64) -> f64 {
        if !self.moving() {
            return self.target;
        }
        let travel = (t - self.t0).max(0.0) / self.ramp;
        if self.target > self.s0 {
            (self.s0 + travel).min(1.0)
        } else {
            (self.s0 - travel).max(0.0)
        }
    }

    /// Rate of the opening (1/s) while moving.
    fn rate(&self) -> f64 {
        if !self.moving() {
            0.0
        } else if self.target > self.s0 {
            1.0 / self.ramp
        } else {
            -1.0 / self.ramp
        }
    }

    /// Takes the commanded state `open` at time `at`.
    fn take(&mut self, at: f64, open: bool) {
        let target = if open { 1.0 } else { 0.0 };
        if target == self.target {
            return;
        }
        let s = self.opening(at);
        self.t0 = at;
        self.target = target;
        self.s0 = if self.ramp == 0.0 { target } else { s };
    }
}

/// The valves of one path.
#[derive(Debug, Clone, PartialEq)]
struct PathDynamics {
    tracks: Vec<Track>,
    classes: Vec<FlowClass>,
    /// Sum of all coefficients (every valve open).
    total: f64,
    queue: VecDeque<Pending>,
    next_seq: u64,
    /// The last code commanded.
    last_code: u64,
    /// Summed coefficient per class at the segment start.
    base: Vec<f64>,
    /// Its rate of change per class over the segment (1/s).
    slope: Vec<f64>,
    /// No valve moving and no command pending: `base` holds the constant coefficients and
    /// `slope` is zero, so settling changes nothing.
    at_rest: bool,
    /// The class of a path with one flow class (`classes[0]`), else `None`; then
    /// `single_base` and `single_slope` are `base[0]` and `slope[0]`, at hand for `flow`.
    single: Option<FlowClass>,
    single_base: f64,
    single_slope: f64,
    /// The fast powers of `classes` under [`FlowLaw::Fast`], else `None` (the exact law).
    fast: Option<Box<[FastPower]>>,
}

impl PathDynamics {
    fn new(table: &DfcuTable) -> Self {
        let tracks: Vec<Track> = table
            .elements
            .iter()
            .map(|e| {
                let class = table
                    .classes
                    .iter()
                    .position(|c| *c == e.class)
                    .expect("a built table lists the class of every valve");
                Track::closed(e, class)
            })
            .collect();
        let total = tracks.iter().map(|t| t.coefficient).sum();
        let nc = table.classes.len();
        Self {
            tracks,
            classes: table.classes.clone(),
            total,
            queue: VecDeque::with_capacity(QUEUE_CAPACITY),
            next_seq: 1,
            last_code: 0,
            base: vec![0.0; nc],
            slope: vec![0.0; nc],
            at_rest: true,
            single: (nc == 1).then(|| table.classes[0]),
            single_base: 0.0,
            single_slope: 0.0,
            fast: None,
        }
    }

    /// The unit flow of class `c` (`class`): the fast law if `FAST` and the path has it,
    /// else the exact one.
    #[inline(always)]
    fn unit_flow<const FAST: bool>(&self, c: usize, class: &FlowClass, p_x: f64, p_y: f64) -> f64 {
        match &self.fast {
            Some(powers) if FAST => class.unit_flow_fast(&powers[c], p_x, p_y),
            _ => class.unit_flow(p_x, p_y),
        }
    }

    fn reset(&mut self) {
        for t in &mut self.tracks {
            t.s0 = 0.0;
            t.t0 = 0.0;
            t.target = 0.0;
            t.applied = 0;
            t.stuck = None;
            t.coefficient = t.nominal_coefficient;
            t.delay = t.nominal_delay;
        }
        self.queue.clear();
        self.next_seq = 1;
        self.last_code = 0;
        self.base.fill(0.0);
        self.slope.fill(0.0);
        self.at_rest = true;
        self.single_base = 0.0;
        self.single_slope = 0.0;
    }

    fn command(&mut self, time: f64, code: u64) {
        if code == self.last_code {
            return;
        }
        self.at_rest = false;
        self.last_code = code;
        self.queue.push_back(Pending {
            seq: self.next_seq,
            time,
            code,
        });
        self.next_seq += 1;
    }

    /// Applies everything due by `t`, fills the segment's base and slope, and returns the
    /// path's next break point.
    fn settle(&mut self, t: f64) -> f64 {
        if self.at_rest {
            // Nothing moves and nothing is due: the same openings, no break point.
            return f64::INFINITY;
        }
        let mut min_applied = u64::MAX;
        // The sequence number of the last command queued: a valve that has taken it has
        // nothing pending.
        let last = self.next_seq - 1;
        for (i, track) in self.tracks.iter_mut().enumerate() {
            let applied = track.applied;
            if applied < last {
                for cmd in self.queue.iter().filter(|c| c.seq > applied) {
                    let at = cmd.time + track.delay;
                    if at > t + TIME_EPSILON {
                        break;
                    }
                    let open = track.wants(cmd.code, i);
                    track.take(at, open);
                    track.applied = cmd.seq;
                }
            }
            if track.moving() && track.motion_end() <= t + TIME_EPSILON {
                track.t0 = track.motion_end();
                track.s0 = track.target;
            }
            min_applied = min_applied.min(track.applied);
        }
        while self.queue.front().is_some_and(|c| c.seq <= min_applied) {
            self.queue.pop_front();
        }
        self.base.fill(0.0);
        self.slope.fill(0.0);
        for track in &self.tracks {
            // A valve at rest adds `target K` and no slope: a closed one adds nothing. The
            // terms left out are +0, and a sum from +0 of terms that are not all -0 is never
            // -0, so leaving them out changes no bit.
            if track.moving() {
                self.base[track.class] += track.opening(t) * track.coefficient;
                self.slope[track.class] += track.rate() * track.coefficient;
            } else if track.target != 0.0 {
                self.base[track.class] += track.target * track.coefficient;
            }
        }
        if self.single.is_some() {
            (self.single_base, self.single_slope) = (self.base[0], self.slope[0]);
        }
        self.at_rest = self.queue.is_empty() && !self.tracks.iter().any(Track::moving);
        self.next_break(t)
    }

    /// The next instant after `t` at which a valve of the path starts or ends a motion.
    fn next_break(&self, t: f64) -> f64 {
        if self.at_rest {
            // No valve moving and nothing pending.
            return f64::INFINITY;
        }
        let mut next = f64::INFINITY;
        let last = self.next_seq - 1;
        for (i, track) in self.tracks.iter().enumerate() {
            if track.moving() && track.motion_end() > t + TIME_EPSILON {
                next = next.min(track.motion_end());
            }
            if track.applied >= last {
                // Every queued command taken: nothing pending for this valve.
                continue;
            }
            let mut target = track.target;
            for cmd in self.queue.iter().filter(|c| c.seq > track.applied) {
                let open = if track.wants(cmd.code, i) { 1.0 } else { 0.0 };
                if open != target {
                    next = next.min(cmd.time + track.delay);
                    break;
                }
                target = open;
            }
        }
        next
    }
}

/// The delay-and-ramp dynamics of the valves of a four-way valve.
///
/// Built once from the four [`DfcuTable`]s; [`command`](Self::command) queues commands,
/// [`settle`](Self::settle) applies them and starts a linear segment, and the
/// evaluation methods ([`flow`](Self::flow), [`coefficients`](Self::coefficients),
/// [`opening`](Self::opening)) are valid at any time from the segment start up to
/// [`next_break`](Self::next_break). Nothing allocates after construction while at most
/// 16 commands are pending per path.
#[derive(Debug, Clone, PartialEq)]
pub struct ValveDynamics {
    paths: PerPath<PathDynamics>,
    segment_start: f64,
    next_break: f64,
    /// Nothing changed since the last [`settle`](Self::settle) (at `segment_start`): settling
    /// again at that time would change nothing (settling is idempotent), so it is skipped.
    settled: bool,
}

impl ValveDynamics {
    /// The dynamics of the valves of `tables`, every valve closed at t = 0.
    pub fn new(tables: &PerPath<DfcuTable>) -> Self {
        Self {
            paths: tables.map(|_, t| PathDynamics::new(t)),
            segment_start: 0.0,
            next_break: f64::INFINITY,
            settled: false,
        }
    }

    /// The dynamics of the valves of `tables` with the flow law `law` (the power of eq 2
    /// exact, or fast within [`FastPower::MAX_RELATIVE_ERROR`]): [`new`](Self::new) with
    /// [`FlowLaw::Exact`].
    pub fn with_flow_law(tables: &PerPath<DfcuTable>, law: FlowLaw) -> Self {
        let mut d = Self::new(tables);
        if law == FlowLaw::Fast {
            for p in Path::ALL {
                let path = d.paths.get_mut(p);
                path.fast = Some(
                    path.classes
                        .iter()
                        .map(|c| FastPower::new(c.exponent))
                        .collect(),
                );
            }
        }
        d
    }

    /// The flow law the valves' flows are evaluated with.
    pub fn flow_law(&self) -> FlowLaw {
        if self.paths.pa.fast.is_some() {
            FlowLaw::Fast
        } else {
            FlowLaw::Exact
        }
    }

    /// Makes valve `fault.valve` of `fault.path` faulty from `time` (s) on, the time of the
    /// present segment start (a plant applies faults between its integration steps):
    /// a stuck valve moves to its stuck state over its ramp from `time` and ignores every
    /// command after; a degraded one passes `flow_factor` times its flow; a slow one waits
    /// `delay_factor` times its delay before each motion it has not started. Returns
    /// `false` (changing nothing) if the path has no such valve. Does not allocate.
    pub fn apply_fault(&mut self, time: f64, fault: &ValveFault) -> bool {
        let time = time.max(self.segment_start);
        self.settle(time);
        self.settled = false;
        let path = self.paths.get_mut(fault.path);
        let Some(track) = path.tracks.get_mut(fault.valve) else {
            return false;
        };
        match fault.kind {
            FaultKind::StuckClosed | FaultKind::StuckOpen => {
                let open = fault.kind == FaultKind::StuckOpen;
                track.stuck = Some(open);
                track.take(time, open);
            }
            FaultKind::Degraded => {
                track.coefficient = track.nominal_coefficient * fault.flow_factor();
            }
            FaultKind::Slow => track.delay = track.nominal_delay * fault.delay_factor(),
        }
        path.at_rest = false;
        self.settle(time);
        true
    }

    /// Closes every valve instantly, forgets pending commands, heals every fault and
    /// restarts at t = 0.
    pub fn reset(&mut self) {
        for p in Path::ALL {
            self.paths.get_mut(p).reset();
        }
        self.segment_start = 0.0;
        self.next_break = f64::INFINITY;
        self.settled = false;
    }

    /// Issues `command` at `time` (s). Paths whose code did not change are left alone;
    /// the others queue the new code. Times must not decrease; an earlier time is taken as
    /// the start of the present segment.
    pub fn command(&mut self, time: f64, command: &ValveCommand) {
        let time = time.max(self.segment_start);
        self.settled = false;
        for p in Path::ALL {
            self.paths.get_mut(p).command(time, *command.get(p));
        }
        self.next_break = Path::ALL
            .iter()
            .map(|&p| self.paths.get(p).next_break(self.segment_start))
            .fold(f64::INFINITY, f64::min);
    }

    /// Applies every command due by `time` (s), ends every motion finished by then, and
    /// starts a linear segment at `time`. Times must not decrease.
    pub fn settle(&mut self, time: f64) {
        if self.settled && time == self.segment_start {
            // Settled at this very time and nothing commanded since (an integrator's
            // `advance` starts where the last one settled): the same segment.
            return;
        }
        let mut next = f64::INFINITY;
        for p in Path::ALL {
            next = next.min(self.paths.get_mut(p).settle(time));
        }
        self.segment_start = time;
        self.next_break = next;
        self.settled = true;
    }

    /// Start of the present segment (s): the time of the last [`settle`](Self::settle).
    pub fn segment_start(&self) -> f64 {
        self.segment_start
    }

    /// The next instant (s) after the segment start at which any valve starts or ends a
    /// motion, given the commands issued so far; `f64::INFINITY` if none is pending.
    pub fn next_break(&self) -> f64 {
        self.next_break
    }

    /// Whether no valve is moving and no command is pending.
    pub fn is_idle(&self) -> bool {
        self.next_break == f64::INFINITY
    }

    /// The distinct flow classes of `path`, in the order of
    /// [`coefficients`](Self::coefficients).
    pub fn classes(&self, path: Path) -> &[FlowClass] {
        &self.paths.get(path).classes
    }

    /// The effective summed coefficient `sum_i s_i(t) K_i` of each flow class of `path` at
    /// time `t` in the present segment, written into `out` (`out.len()` = number of
    /// classes).
    pub fn coefficients(&self, path: Path, t: f64, out: &mut [f64]) {
        let p = self.paths.get(path);
        let dt = t - self.segment_start;
        for ((o, b), s) in out.iter_mut().zip(&p.base).zip(&p.slope) {
            *o = (b + s * dt).max(0.0);
        }
    }

    /// Flow (m^3/s) of `path` from X at `p_x` to Y at `p_y` (Pa) at time `t` in the present
    /// segment: `sum_c C_c(t) unit_flow_c(p_x, p_y)`, one flow-law evaluation per class;
    /// a class with no open valve costs nothing.
    #[inline(always)]
    pub fn flow(&self, path: Path, t: f64, p_x: f64, p_y: f64) -> f64 {
        match self.flow_law() {
            FlowLaw::Exact => self.flow_with::<false>(path, t, p_x, p_y),
            FlowLaw::Fast => self.flow_with::<true>(path, t, p_x, p_y),
        }
    }

    /// [`flow`](Self::flow) with the law fixed at compile time, for an integrator that
    /// instantiates its loop per law ([`flow_law`](Self::flow_law)): `FAST = false`, the
    /// exact law whatever the dynamics were built with; `true`, the fast law if they were
    /// built with it.
    #[inline(always)]
    pub fn flow_with<const FAST: bool>(&self, path: Path, t: f64, p_x: f64, p_y: f64) -> f64 {
        let p = self.paths.get(path);
        let dt = t - self.segment_start;
        if let Some(class) = p.single {
            // One class (every built-in valve): the loop below for one class, bit for bit
            // (`0.0 + ...` as the loop's sum from zero), without its bookkeeping.
            let k = p.single_base + p.single_slope * dt;
            return if k > 0.0 {
                0.0 + k * p.unit_flow::<FAST>(0, &class, p_x, p_y)
            } else {
                0.0
            };
        }
        let mut q = 0.0;
        for (c, ((b, s), class)) in p.base.iter().zip(&p.slope).zip(&p.classes).enumerate() {
            let k = b + s * dt;
            if k > 0.0 {
                q += k * p.unit_flow::<FAST>(c, class, p_x, p_y);
            }
        }
        q
    }

    /// Opening of `path` at time `t` in the present segment as a fraction of its full
    /// coefficient: `sum_i s_i K_i / sum_i K_i` (0 ... 1).
    pub fn opening(&self, path: Path, t: f64) -> f64 {
        let p = self.paths.get(path);
        let dt = t - self.segment_start;
        let open: f64 = p.base.iter().zip(&p.slope).map(|(b, s)| b + s * dt).sum();
        (open / p.total).clamp(0.0, 1.0)
    }

    /// Opening `s_i` (0 ... 1) of valve `valve` of `path` at time `t` in the present
    /// segment; `None` if the path has no such valve.
    pub fn valve_opening(&self, path: Path, valve: usize, t: f64) -> Option<f64> {
        self.paths.get(path).tracks.get(valve).map(|tr| {
            if tr.moving() {
                tr.opening(t.max(self.segment_start))
            } else {
                tr.target
            }
        })
    }

    /// The last code commanded on `path`.
    pub fn commanded(&self, path: Path) -> u64 {
        self.paths.get(path).last_code
    }

    /// Number of commands of `path` that some valve has not taken yet.
    pub fn pending(&self, path: Path) -> usize {
        self.paths.get(path).queue.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codings::{Custom, CustomValve, ValveSpec};
    use crate::four_way::paper_equal_4x16;
    use dh_core::build_tables;

    fn paper() -> ValveDynamics {
        ValveDynamics::new(&build_tables(&paper_equal_4x16()).unwrap())
    }

    fn cmd(pa: u64) -> ValveCommand {
        PerPath {
            pa,
            at: 0,
            pb: 0,
            bt: 0,
        }
    }

    #[test]
    fn delay_then_ramp() {
        let mut d = paper();
        d.command(0.0, &cmd(u64::MAX));
        d.settle(0.0);
        assert_eq!(d.next_break(), 2.5e-3);
        assert_eq!(d.opening(Path::PA, 2.5e-3), 0.0);
        d.settle(2.5e-3);
        assert!((d.next_break() - 3.5e-3).abs() < 1e-15);
        assert!((d.opening(Path::PA, 3.0e-3) - 0.5).abs() < 1e-12);
        d.settle(3.5e-3);
        assert!(d.is_idle());
        assert_eq!(d.opening(Path::PA, 10.0), 1.0);
        assert_eq!(d.pending(Path::PA), 0);
    }

    #[test]
    fn repeated_code_is_no_change() {
        let mut d = paper();
        d.command(0.0, &cmd(0));
        d.settle(0.0);
        assert!(d.is_idle());
        assert_eq!(d.pending(Path::PA), 0);
    }

    #[test]
    fn reversal_mid_ramp_starts_where_the_valve_is() {
        let mut d = paper();
        d.command(0.0, &cmd(1));
        d.command(0.4e-3, &cmd(0));
        d.settle(0.0);
        assert_eq!(d.next_break(), 2.5e-3);
        d.settle(2.5e-3);
        // The reversal arrives at 2.9 ms, before the opening ends at 3.5 ms.
        assert!((d.next_break() - 2.9e-3).abs() < 1e-15);
        d.settle(2.9e-3);
        let s = d.valve_opening(Path::PA, 0, 2.9e-3).unwrap();
        assert!((s - 0.4).abs() < 1e-9, "{s}");
        // Closing from 0.4 takes 0.4 ms.
        assert!((d.next_break() - 3.3e-3).abs() < 1e-12);
        assert!((d.valve_opening(Path::PA, 0, 3.1e-3).unwrap() - 0.2).abs() < 1e-9);
        d.settle(3.3e-3);
        assert!(d.is_idle());
        assert_eq!(d.valve_opening(Path::PA, 0, 3.3e-3), Some(0.0));
    }

    #[test]
    fn stuck_valves_ignore_commands() {
        let mut d = paper();
        d.command(0.0, &cmd(0b11));
        d.settle(0.0);
        d.settle(3.5e-3);
        assert_eq!(d.valve_opening(Path::PA, 1, 3.5e-3), Some(1.0));
        // Valve 1 sticks closed at 5 ms: it closes over its ramp from there, no delay.
        let closed = ValveFault::new(Path::PA, 1, FaultKind::StuckClosed, 5e-3);
        assert!(d.apply_fault(5e-3, &closed));
        assert!((d.next_break() - 6e-3).abs() < 1e-15);
        d.settle(5.5e-3);
        assert!((d.valve_opening(Path::PA, 1, 5.5e-3).unwrap() - 0.5).abs() < 1e-12);
        d.settle(6e-3);
        assert_eq!(d.valve_opening(Path::PA, 1, 6e-3), Some(0.0));
        // Valve 2 sticks open at 7 ms; commands change neither.
        assert!(d.apply_fault(
            7e-3,
            &ValveFault::new(Path::PA, 2, FaultKind::StuckOpen, 7e-3)
        ));
        d.command(8e-3, &cmd(0b10));
        d.settle(20e-3);
        assert_eq!(d.valve_opening(Path::PA, 0, 20e-3), Some(0.0));
        assert_eq!(d.valve_opening(Path::PA, 1, 20e-3), Some(0.0));
        assert_eq!(d.valve_opening(Path::PA, 2, 20e-3), Some(1.0));
        assert!(!d.apply_fault(20e-3, &ValveFault::new(Path::PA, 16, FaultKind::Slow, 0.0)));
        d.reset();
        d.command(0.0, &cmd(0b10));
        d.settle(3.5e-3);
        assert_eq!(
            d.valve_opening(Path::PA, 1, 3.5e-3),
            Some(1.0),
            "reset heals"
        );
    }

    #[test]
    fn degraded_and_slow_valves() {
        let tables = build_tables(&paper_equal_4x16()).unwrap();
        let unit = tables.pa.elements[0].flow_coefficient;
        let mut d = ValveDynamics::new(&tables);
        let degraded = ValveFault {
            flow_factor: Some(0.25),
            ..ValveFault::new(Path::PA, 0, FaultKind::Degraded, 0.0)
        };
        assert!(d.apply_fault(0.0, &degraded));
        assert!(d.apply_fault(0.0, &ValveFault::new(Path::PA, 1, FaultKind::Slow, 0.0)));
        d.command(0.0, &cmd(0b11));
        d.settle(0.0);
        assert_eq!(d.next_break(), 2.5e-3);
        d.settle(3.5e-3);
        let mut k = [0.0];
        d.coefficients(Path::PA, 3.5e-3, &mut k);
        assert!(
            (k[0] - 0.25 * unit).abs() < 1e-20,
            "the slow valve waits 7.5 ms"
        );
        d.settle(7.5e-3);
        d.settle(8.5e-3);
        d.coefficients(Path::PA, 8.5e-3, &mut k);
        assert!((k[0] - 1.25 * unit).abs() < 1e-20);
    }

    #[test]
    fn one_class_flow_is_the_summed_coefficient_times_the_law() {
        let mut d = paper();
        let tables = build_tables(&paper_equal_4x16()).unwrap();
        let class = tables.pa.classes[0];
        d.command(0.0, &cmd(0b1011));
        let mut c = [0.0];
        for k in 0..200 {
            let t = k as f64 * 2.5e-5;
            d.settle(t);
            for (p_x, p_y) in [(1e7, 5e6), (3e6, 8e6), (0.0, 0.0), (1e7, 0.0)] {
                d.coefficients(Path::PA, t, &mut c);
                let expect = if c[0] > 0.0 {
                    0.0 + c[0] * class.unit_flow(p_x, p_y)
                } else {
                    0.0
                };
                assert_eq!(
                    d.flow(Path::PA, t, p_x, p_y).to_bits(),
                    expect.to_bits(),
                    "{t}"
                );
                assert_eq!(d.flow(Path::AT, t, p_x, p_y).to_bits(), 0.0f64.to_bits());
            }
        }
    }

    #[test]
    fn flow_groups_by_class() {
        let mut fast = ValveSpec::paper();
        fast.delay = 0.0;
        fast.ramp = 0.0;
        fast.exponent = 0.5;
        let custom = Custom {
            valves: vec![
                CustomValve {
                    spec: ValveSpec::paper(),
                    size: None,
                },
                CustomValve {
                    spec: fast,
                    size: None,
                },
            ],
            openings: None,
        };
        let mut valve = paper_equal_4x16();
        valve.pa = Box::new(custom);
        let tables = build_tables(&valve).unwrap();
        let mut d = ValveDynamics::new(&tables);
        assert_eq!(d.classes(Path::PA).len(), 2);
        d.command(0.0, &cmd(0b11));
        d.settle(0.0);
        // The instant valve is open, the paper one waits.
        let q = d.flow(Path::PA, 0.0, 1e7, 5e6);
        let expect = tables.pa.code_flow(0b10, 1e7, 5e6);
        assert!((q - expect).abs() < 1e-15 * expect.abs().max(1.0));
        d.settle(3.5e-3);
        let q = d.flow(Path::PA, 3.5e-3, 1e7, 5e6);
        let expect = tables.pa.code_flow(0b11, 1e7, 5e6);
        assert!((q - expect).abs() < 1e-12 * expect);
    }
}
