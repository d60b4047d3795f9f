//! The switching penalty (`switch_weight`): both searches minimise eq 8 plus `W_s` per
//! switching valve exactly (their bounds and pruning stay exact), and weight 0 is the
//! paper's controller.

use super::exhaustive::all_pairs_min;
use super::tests::{assert_same_steps, context_for, reference_choice, Unbounded};
use super::*;
use dh_core::fixtures::Lcg;
use dh_core::{CylinderGeometry, ForceControllerConfig};

/// A sequence of samples near the balanced pressures with small forces, as in a tracking
/// run, where consecutive commands overlap and the switching term decides.
fn samples(n: usize) -> Vec<(Measurements, f64)> {
    let mut r = Lcg(0x5717c4);
    let mut unit = move || r.unit();
    (0..n)
        .map(|k| {
            let m = Measurements {
                time: 4e-3 * k as f64,
                position: 0.2 + 0.12 * unit(),
                velocity: 0.45 * unit() - 0.225,
                pressure_a: 4.29e6 + 1e6 * (unit() - 0.5),
                pressure_b: 5.71e6 + 1e6 * (unit() - 0.5),
                supply_pressure: 10e6,
                tank_pressure: 0.0,
            };
            (m, 2e3 * unit() - 1e3)
        })
        .collect()
}

/// Valves of side candidate `j` whose state differs from `previous` (inlet, outlet codes).
fn changes(side: &SideCandidates, j: usize, previous: (u64, u64)) -> f64 {
    let (i, o) = side.codes(j);
    f64::from((i ^ previous.0).count_ones() + (o ^ previous.1).count_ones())
}

#[test]
fn the_exhaustive_search_minimises_eq_8_with_the_switching_term_exactly() {
    let g = CylinderGeometry::paper();
    let w = 15.0;
    for valve in [dh_valves::binary_4x4(), dh_valves::paper_equal_4x16()] {
        let ctx = context_for(&g, &valve);
        let mut config = ExhaustiveSearchConfig::paper();
        config.settings.switch_weight = w;
        let mut fast = config.build(&ctx).unwrap();
        config.settings.estimator = Box::new(Unbounded);
        let mut full = config.build(&ctx).unwrap();
        let mut all = NCandSearchConfig::new(usize::MAX);
        all.settings.switch_weight = w;
        let mut all = all.build(&ctx).unwrap();
        let mut sides = Sides::build(&ctx, 1.5e9).unwrap();
        let mut previous = ValveCommand::default();
        let (mut c1, mut c2, mut c3) = Default::default();
        let mut differs = 0;
        for (k, (m, f)) in samples(120).iter().enumerate() {
            fast.step(m, *f, &mut c1);
            full.step(m, *f, &mut c2);
            all.step(m, *f, &mut c3);
            // The reference: eq 8 plus W_s per switching valve.
            let ca: Vec<f64> = (0..sides.a.len())
                .map(|j| {
                    2.0 * sides.a.sizes[j] + w * changes(&sides.a, j, (previous.pa, previous.at))
                })
                .collect();
            let cb: Vec<f64> = (0..sides.b.len())
                .map(|j| {
                    2.0 * sides.b.sizes[j] + w * changes(&sides.b, j, (previous.pb, previous.bt))
                })
                .collect();
            let r = reference_choice(&mut sides, m, *f, &ca, &cb);
            assert_eq!(c1, r.command, "sample {k}");
            assert_eq!(c2, r.command, "sample {k}");
            assert_eq!(c3, r.command, "sample {k}");
            assert_eq!(fast.prediction(), r.prediction, "sample {k}");
            // The switching-blind choice differs at some samples: the term is exercised.
            let w0: Vec<f64> = sides.a.sizes.iter().map(|s| 2.0 * s).collect();
            let w0b: Vec<f64> = sides.b.sizes.iter().map(|s| 2.0 * s).collect();
            differs += usize::from(all_pairs_min(&r.force_a, &w0, &r.force_b, &w0b).1 != r.pair);
            previous = r.command;
        }
        assert!(differs > 10, "{differs}");
    }
}

#[test]
fn the_bounded_n_cand_search_with_a_switch_weight_equals_the_full_one() {
    let g = CylinderGeometry::paper();
    for valve in [dh_valves::paper_equal_4x16(), dh_valves::binary_4x4()] {
        let ctx = context_for(&g, &valve);
        for n in [1, 6, 17] {
            let mut config = NCandSearchConfig::new(n);
            config.settings.switch_weight = 8.0;
            let mut fast = config.build(&ctx).unwrap();
            config.settings.estimator = Box::new(Unbounded);
            let mut full = config.build(&ctx).unwrap();
            assert_same_steps(&mut *fast, &mut *full, &samples(200), &format!("n = {n}, "));
        }
    }
}

#[test]
fn a_zero_switch_weight_is_the_paper_controller_and_a_larger_one_switches_less() {
    let g = CylinderGeometry::paper();
    let valve = dh_valves::paper_equal_4x16();
    let ctx = context_for(&g, &valve);
    let switches = |w: f64| {
        let mut config = NCandSearchConfig::paper();
        config.settings.switch_weight = w;
        let mut c = config.build(&ctx).unwrap();
        let mut paper = NCandSearchConfig::paper().build(&ctx).unwrap();
        let (mut cmd, mut paper_cmd) = (ValveCommand::default(), ValveCommand::default());
        let (mut n, mut same) = (0, true);
        for (m, f) in samples(300) {
            let before = cmd;
            c.step(&m, f, &mut cmd);
            paper.step(&m, f, &mut paper_cmd);
            same &= cmd == paper_cmd && c.prediction() == paper.prediction();
            n += (before.pa ^ cmd.pa).count_ones()
                + (before.at ^ cmd.at).count_ones()
                + (before.pb ^ cmd.pb).count_ones()
                + (before.bt ^ cmd.bt).count_ones();
        }
        (n, same)
    };
    let (n0, same0) = switches(0.0);
    assert!(same0, "switch_weight = 0 must be the paper's controller");
    let (n20, same20) = switches(20.0);
    assert!(!same20);
    // Random samples jump far from one to the next, so most switchings are needed; the
    // closed-loop test (tests/energy.rs) shows the reduction on a tracking run.
    assert!(n20 < n0, "{n20} vs {n0}");
}

#[test]
fn the_core_counts_switchings_from_the_previous_command() {
    let g = CylinderGeometry::paper();
    let valve = dh_valves::paper_equal_4x16();
    let ctx = context_for(&g, &valve);
    let mut s = SearchSettings::paper();
    s.switch_weight = 3.0;
    let mut core = s.build(&ctx).unwrap();
    assert_eq!(core.switch_weight(), 3.0);
    let side = core.side(Chamber::A).clone();
    // From closed valves: candidate j costs 2 b^T u + 3 (its open valves).
    for j in 0..side.len() {
        let (i, o) = side.codes(j);
        let open = f64::from(i.count_ones() + o.count_ones());
        assert_eq!(
            core.weighted_size(Chamber::A, j),
            2.0 * side.sizes[j] + 3.0 * open
        );
    }
    let command = ValveCommand {
        pa: 0b111,
        at: 0,
        pb: 0,
        bt: 0b1,
    };
    core.note_command(&command);
    assert_eq!(core.previous_command(), command);
    let j = (0..side.len())
        .find(|&j| side.codes(j) == (0b111, 0))
        .unwrap();
    assert_eq!(core.weighted_size(Chamber::A, j), 2.0 * 3.0);
    let j = (0..side.len())
        .find(|&j| side.codes(j) == (0b1, 0b1))
        .unwrap();
    assert_eq!(core.weighted_size(Chamber::A, j), 2.0 * 2.0 + 3.0 * 3.0);
    let b = core.side(Chamber::B).clone();
    let j = (0..b.len()).find(|&j| b.codes(j) == (0, 0)).unwrap();
    assert_eq!(core.weighted_size(Chamber::B, j), 3.0);
    // Refused below zero, naming the field.
    s.switch_weight = -1.0;
    assert_eq!(s.build(&ctx).unwrap_err().field(), Some("switch_weight"));
}

/// With faults known or valves circulating, the command names the valves that realise a
/// candidate, and the switchings are counted on those: holding the present opening costs
/// no switch, one valve more costs one. (Counted on the nominal codes, holding opening 5 of
/// PA with valve 3 stuck closed cost 2 switches, valves 3 and 5, and with the rings
/// holding valve 1 open cost 2, valves 0 and 1; the independent oracle's choicecheck.py
/// found it.)
#[test]
fn switchings_are_counted_on_the_valves_that_realise_a_candidate() {
    use dh_core::faults::conditions_of;
    use dh_core::{FaultKind, Path, ValveFault};
    let g = CylinderGeometry::paper();
    let valve = dh_valves::paper_equal_4x16();
    let ctx = context_for(&g, &valve);
    let mut s = SearchSettings::paper();
    s.switch_weight = 10.0;
    let mut core = s.build(&ctx).unwrap();
    let side = core.side(Chamber::A).clone();
    let candidate = |pa: u64, at: u64| (0..side.len()).find(|&j| side.codes(j) == (pa, at));
    let (five, six) = (
        candidate(0b11111, 0).unwrap(),
        candidate(0b111111, 0).unwrap(),
    );
    let b0 = (0..core.side(Chamber::B).len())
        .find(|&j| core.side(Chamber::B).codes(j) == (0, 0))
        .unwrap();
    let refs = (4e6, 5e6);
    let mut command = ValveCommand::default();

    // PA valve 3 stuck closed: opening 5 is valves 0, 1, 2, 4, 5.
    core.set_conditions(&conditions_of(&[ValveFault::new(
        Path::PA,
        3,
        FaultKind::StuckClosed,
        0.0,
    )]));
    core.apply(five, b0, refs, &mut command);
    assert_eq!(command.pa, 0b110111);
    assert_eq!(core.weighted_size(Chamber::A, five), 2.0 * 5.0);
    assert_eq!(core.weighted_size(Chamber::A, six), 2.0 * 6.0 + 10.0);

    // Circulating, healthy: opening 1 from all closed is valve 1 (one past the empty run).
    let mut core = s.build(&ctx).unwrap();
    core.set_wear_levelling(true);
    let one = candidate(0b1, 0).unwrap();
    let two = candidate(0b11, 0).unwrap();
    core.apply(one, b0, refs, &mut command);
    assert_eq!(command.pa, 0b10);
    assert_eq!(core.weighted_size(Chamber::A, one), 2.0);
    assert_eq!(core.weighted_size(Chamber::A, two), 2.0 * 2.0 + 10.0);
    let closed = candidate(0, 0).unwrap();
    assert_eq!(core.weighted_size(Chamber::A, closed), 10.0);
}
