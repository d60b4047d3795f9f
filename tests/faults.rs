//! Valve faults (issue 11): in the plant, in the fault-aware searches (`known`), the
//! circulating assignment (wear levelling) and the online identifier (`identify`). Short
//! horizons: the paper trajectory holds until 0.5 s and moves from 0.5 to 1.5 s.

use dh::controllers::NCandSearchConfig;
use dh::core::{
    Chamber, ChamberModel, CylinderGeometry, DhError, FaultKind, FaultMode, FlowClass,
    ForceController, ForceControllerConfig, Measurements, PerPath, Plant, PlantConfig,
    PlantContext, Prediction, Scenario, Trace, ValveCommand, ValveConditions, ValveFault,
};
use dh::core::{ControlContext, Path};
use dh::plants::{Cylinder, CylinderConfig};
use dh::presets;
use dh::valves::paper_equal_4x16;

fn run(s: &Scenario) -> (Trace, dh::core::Metrics, dh::core::FaultReport) {
    let mut sim = s.build().unwrap();
    let trace = sim.run().unwrap();
    (trace, sim.metrics(), sim.fault_report())
}

fn paper(duration: f64) -> Scenario {
    let mut s = presets::paper_tracking(250.0);
    s.run.duration = Some(duration);
    s
}

fn with(mut s: Scenario, mode: FaultMode, faults: &[ValveFault]) -> Scenario {
    s.fault_handling.mode = mode;
    s.faults = faults.to_vec();
    s
}

fn max_error(m: &dh::core::Metrics) -> f64 {
    m.max_position_error_m.unwrap()
}

/// Telling a controller that every valve is healthy (what `known` and `identify` do when
/// the run is built) changes nothing, bit for bit, for both searches.
#[test]
fn healthy_conditions_change_nothing() {
    let mut binary = presets::binary_4x4(true);
    binary.run.duration = Some(0.6);
    for s in [paper(0.8), binary] {
        let (plain, ..) = run(&s);
        let (known, _, report) = run(&with(s.clone(), FaultMode::Known, &[]));
        assert_eq!(plain, known, "{}", s.name);
        assert!(report.faults.is_empty() && report.identified.is_empty());
    }
}

fn cylinder(blocked: bool) -> Cylinder {
    let mut c = CylinderConfig::paper(250.0);
    c.blocked = blocked;
    let geometry = CylinderGeometry::paper();
    c.build_plant(&PlantContext {
        geometry: &geometry,
        valve: &paper_equal_4x16(),
    })
    .unwrap()
}

/// The pressure rate (Pa/s) of chamber A of the blocked paper cylinder with `open` valves
/// of PA fully open (eq 1a, 2).
fn rate_of(plant: &Cylinder, open: f64) -> f64 {
    let g = CylinderGeometry::paper();
    let s = plant.state();
    let unit = FlowClass::PAPER.unit_flow(1e7, s.pressure_a);
    let k = FlowClass::PAPER.coefficient_for(dh::core::units::lpm(1.3), dh::core::units::mpa(3.5));
    let model: ChamberModel = g.chamber(Chamber::A);
    model.pressure_rate(1.2e9, open * k * unit, s.position, 0.0)
}

/// Checks that the blocked paper cylinder with `fault` and all 16 PA valves commanded open
/// from t = 0 has, at 4 ms, chamber A's pressure rate of `open` fully open valves.
fn all_open_flow(fault: &ValveFault, open: f64) {
    let mut p = cylinder(true);
    p.apply_fault(fault).unwrap();
    p.command(&PerPath {
        pa: 0xffff,
        ..PerPath::default()
    });
    p.advance(4e-3).unwrap();
    let rate = p.derivative()[2];
    assert!((rate - rate_of(&p, open)).abs() < 1e-9 * rate, "{rate}");
}

/// A stuck-closed valve passes nothing whatever is commanded, a stuck-open one passes its
/// flow commanded closed, a degraded one its factor: checked on the pressure rate of the
/// blocked piston against eq 1a with the valves' flows.
#[test]
fn faulty_valves_in_the_plant() {
    // All 16 PA valves commanded open, valve 3 stuck closed at 0: 15 flow.
    all_open_flow(
        &ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.0),
        15.0,
    );
    // Nothing commanded, valve 5 stuck open at 1 ms: it opens over its 1 ms ramp at once.
    let mut p = cylinder(true);
    p.advance(1e-3).unwrap();
    p.apply_fault(&ValveFault::new(Path::PA, 5, FaultKind::StuckOpen, 1e-3))
        .unwrap();
    p.advance(0.5e-3).unwrap();
    assert!((p.state().opening.pa - 0.5 / 16.0).abs() < 1e-12);
    p.advance(1.5e-3).unwrap();
    let rate = p.derivative()[2];
    assert!(
        rate > 0.0 && (rate - rate_of(&p, 1.0)).abs() < 1e-9 * rate,
        "{rate}"
    );
    // Degraded to a quarter: 15.25 valves' flow with all open.
    let degraded = ValveFault {
        flow_factor: Some(0.25),
        ..ValveFault::new(Path::PA, 0, FaultKind::Degraded, 0.0)
    };
    all_open_flow(&degraded, 15.25);
    // A valve the DFCU does not have is refused.
    let e = cylinder(true)
        .apply_fault(&ValveFault::new(Path::BT, 16, FaultKind::Slow, 0.0))
        .unwrap_err();
    assert_eq!(e.field(), Some("valve"));
}

/// A fault whose onset falls between two sensor samples is applied at its onset: the
/// plant's integration stops there. A stuck-open valve commanded closed changes the flow
/// at its onset.
#[test]
fn onsets_between_samples_are_exact() {
    let healthy = paper(0.02);
    let onset = 0.0105;
    let stuck = ValveFault::new(Path::PA, 7, FaultKind::StuckOpen, onset);
    let faulty = with(healthy.clone(), FaultMode::None, &[stuck]);
    let (h, ..) = run(&healthy);
    let (f, _, report) = run(&faulty);
    assert_eq!(report.faults[0].fault_effective_at_s, Some(onset));
    // At 11 ms the commands are still the same (the next control sample is at 12 ms) and
    // the stuck valve is half-way through its 1 ms ramp: 0.5 of 16 valves more.
    let at = |t: &Trace, time: f64| {
        t.rows
            .iter()
            .find(|r| (r.time - time).abs() < 1e-9)
            .unwrap()
            .state
    };
    let (sh, sf) = (at(&h, 0.011), at(&f, 0.011));
    assert!((sf.opening.pa - sh.opening.pa - 0.5 / 16.0).abs() < 1e-12);
    assert_eq!(
        at(&h, 0.010),
        at(&f, 0.010),
        "nothing changes before the onset"
    );
}

/// `known`: with the paper's equal valves, a stuck-closed valve is re-coded around (the
/// other valves realise every opening but the full one): the tracking is the healthy
/// run's, while the unaware controller loses accuracy.
#[test]
fn known_faults_are_worked_around() {
    let stuck = [ValveFault::new(Path::PA, 1, FaultKind::StuckClosed, 0.5)];
    let (_, healthy, _) = run(&paper(1.2));
    let (_, none, _) = run(&with(paper(1.2), FaultMode::None, &stuck));
    let (trace, known, report) = run(&with(paper(1.2), FaultMode::Known, &stuck));
    let (e0, e1, e2) = (max_error(&healthy), max_error(&none), max_error(&known));
    assert!((e2 - e0).abs() <= 0.01 * e0, "known {e2} vs healthy {e0}");
    assert!(e1 > 1.2 * e0, "none {e1} vs healthy {e0}");
    // The known controller never commands the stuck valve after the onset.
    assert!(trace
        .rows
        .iter()
        .filter(|r| r.time >= 0.5)
        .all(|r| r.command.pa & 0b10 == 0));
    assert_eq!(report.faults[0].fault_effective_at_s, None);
}

/// With binary valves the reachable set shrinks: the known exhaustive search never
/// commands the stuck valve, the unaware one does.
#[test]
fn binary_valves_lose_their_stuck_valve() {
    let mut s = presets::binary_4x4(true);
    s.run.duration = Some(0.8);
    let stuck = [ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.5)];
    let (none, ..) = run(&with(s.clone(), FaultMode::None, &stuck));
    let (known, ..) = run(&with(s, FaultMode::Known, &stuck));
    let uses = |t: &Trace| {
        t.rows
            .iter()
            .any(|r| r.time >= 0.5 && r.command.pa & 0b1000 != 0)
    };
    assert!(uses(&none));
    assert!(!uses(&known));
}

/// The circulating assignment: the same flows (so nearly the same run), about as many
/// switches, spread over the valves.
#[test]
fn wear_levelling_spreads_the_switches() {
    let mut paper_assignment = paper(1.6);
    paper_assignment.fault_handling.wear_levelling = Some(false);
    let mut circulating = paper_assignment.clone();
    circulating.fault_handling.wear_levelling = Some(true);
    let (_, m0, w0) = run(&paper_assignment);
    let (_, m1, w1) = run(&circulating);
    let (e0, e1) = (max_error(&m0), max_error(&m1));
    assert!((e1 - e0).abs() < 0.05 * e0, "{e0} vs {e1}");
    let (t0, t1) = (m0.total_switches() as f64, m1.total_switches() as f64);
    assert!((t1 - t0).abs() < 0.05 * t0, "{t0} vs {t1} switches");
    assert!(
        w1.wear.max_over_mean < 0.7 * w0.wear.max_over_mean,
        "{:?} vs {:?}",
        w0.wear,
        w1.wear
    );
    for p in Path::ALL {
        assert!(w1.wear.max_valve_switches.get(p) <= w0.wear.max_valve_switches.get(p));
    }
}

/// `identify`: a stuck valve that changes the flow is found (right valve, right kind)
/// within 0.5 s, and a healthy run flags nothing (B = 700 MPa against B_hat = 1500 MPa).
#[test]
fn the_identifier_finds_stuck_valves_and_no_healthy_one() {
    let mut soft = paper(1.5);
    soft.fault_handling.mode = FaultMode::Identify;
    let mut plant = CylinderConfig::paper(250.0);
    plant.bulk_modulus = 7e8;
    soft.plant = Box::new(plant);
    let (_, _, report) = run(&soft);
    assert!(report.identified.is_empty(), "{:?}", report.identified);
    assert!(
        report.wear_levelling,
        "identify circulates the valves by default"
    );
    finds_each_stuck_valve(|_| {});
}

/// Runs the paper's tracking under `identify` (1.2 s, `configure`d) once with PA valve 3
/// stuck closed and once with BT valve 6 stuck open, both from 0.5 s, and checks that each
/// is identified within 0.5 s (its identification delay is that valve's with that kind)
/// and is the only valve reported.
fn finds_each_stuck_valve(configure: impl Fn(&mut Scenario)) {
    for fault in [
        ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.5),
        ValveFault::new(Path::BT, 6, FaultKind::StuckOpen, 0.5),
    ] {
        let mut s = with(paper(1.2), FaultMode::Identify, &[fault]);
        configure(&mut s);
        let (_, _, report) = run(&s);
        let o = &report.faults[0];
        let delay = o.identification_delay_s.unwrap_or(f64::INFINITY);
        assert!(delay <= 0.5, "{fault:?}: {o:?} {:?}", report.identified);
        assert_eq!(report.identified.len(), 1, "{:?}", report.identified);
    }
}

/// The greedy fit (`fit = "greedy"`) finds the same two faults.
#[test]
fn the_greedy_fit_finds_them_too() {
    use dh::controllers::{identify::Fit, FlowBalanceConfig};
    finds_each_stuck_valve(|s| {
        s.fault_handling.identifier = Some(Box::new(FlowBalanceConfig {
            fit: Fit::Greedy,
            ..Default::default()
        }));
    });
}

/// Without the circulating assignment the paper's coding never opens PA valves 12-15 in
/// this run (at most 12 valves), so a stuck-open one among them cannot be told from the
/// others: the detection is reported unresolved with exactly those four valves, and the
/// controller commands none of them afterwards.
#[test]
fn indistinguishable_valves_are_reported_as_a_set() {
    let mut s = with(
        paper(1.5),
        FaultMode::Identify,
        &[ValveFault::new(Path::PA, 13, FaultKind::StuckOpen, 0.5)],
    );
    s.fault_handling.wear_levelling = Some(false);
    let (trace, _, report) = run(&s);
    assert_eq!(report.identified.len(), 1, "{:?}", report.identified);
    let found = &report.identified[0];
    let mut set: Vec<(Path, usize, FaultKind)> = found
        .consistent_with
        .as_slice()
        .iter()
        .map(|m| (m.path, m.valve, m.kind))
        .collect();
    assert_eq!(
        set[0],
        (found.path, found.valve, found.kind),
        "this one first"
    );
    set.sort_by_key(|m| m.1);
    let expected: Vec<_> = (12..16)
        .map(|v| (Path::PA, v, FaultKind::StuckOpen))
        .collect();
    assert_eq!(set, expected);
    assert!(report.faults[0].suspected_at_s.is_some());
    assert!(trace
        .rows
        .iter()
        .filter(|r| r.time > found.time_s + 4e-3)
        .all(|r| r.command.pa & 0xf000 == 0));
}

/// A plant that does not model valve faults (the trait's default).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct NoFaultPlant;

#[typetag::serde(name = "test_no_fault_plant")]
impl PlantConfig for NoFaultPlant {
    fn build(&self, ctx: &PlantContext<'_>) -> dh::core::Result<Box<dyn Plant>> {
        Ok(Box::new(Unaware(
            CylinderConfig::paper(250.0).build_plant(ctx)?,
        )))
    }
}

#[derive(Debug, Clone)]
struct Unaware(Cylinder);

impl Plant for Unaware {
    fn command(&mut self, command: &ValveCommand) {
        self.0.command(command);
    }
    fn advance(&mut self, duration: f64) -> dh::core::Result<()> {
        self.0.advance(duration)
    }
    fn state(&self) -> dh::core::PlantState {
        self.0.state()
    }
    fn sense(&self) -> Measurements {
        self.0.sense()
    }
}

/// A force controller that does not take valve conditions into account.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct PlainController;

#[typetag::serde(name = "test_condition_blind_controller")]
impl ForceControllerConfig for PlainController {
    fn build(&self, ctx: &ControlContext<'_>) -> dh::core::Result<Box<dyn ForceController>> {
        Ok(Box::new(Blind(
            NCandSearchConfig::paper().build_search(ctx)?,
        )))
    }
}

#[derive(Debug, Clone)]
struct Blind(dh::controllers::NCandSearch);

impl ForceController for Blind {
    fn step(&mut self, m: &Measurements, f: f64, command: &mut ValveCommand) {
        self.0.step(m, f, command);
    }
    fn prediction(&self) -> Prediction {
        self.0.prediction()
    }
}

fn build_error(s: &Scenario) -> DhError {
    s.build().expect_err("refused")
}

/// Bad faults and handling are refused when the scenario is built, naming the field.
#[test]
fn faults_and_handling_are_validated() {
    let fault = |f: ValveFault| with(paper(0.1), FaultMode::None, &[f]);
    let e = build_error(&fault(ValveFault::new(
        Path::AT,
        16,
        FaultKind::StuckOpen,
        0.0,
    )));
    assert_eq!(e.field(), Some("faults[0].valve"));
    assert!(e.is_input() && e.to_string().contains("16 valves"), "{e}");
    let e = build_error(&fault(ValveFault {
        flow_factor: Some(1.5),
        ..ValveFault::new(Path::PA, 0, FaultKind::Degraded, 0.0)
    }));
    assert_eq!(e.field(), Some("faults[0].flow_factor"));
    let e = build_error(&fault(ValveFault::new(
        Path::PA,
        0,
        FaultKind::StuckOpen,
        f64::NAN,
    )));
    assert_eq!(e.field(), Some("faults[0].at"));
    let mut s = fault(ValveFault::new(Path::PA, 0, FaultKind::StuckOpen, 0.0));
    s.plant = Box::new(NoFaultPlant);
    let e = build_error(&s);
    assert_eq!(e.field(), Some("faults[0]"));
    // The refusals name the controller's type.
    let mut s = with(paper(0.1), FaultMode::Known, &[]);
    s.controller = Box::new(PlainController);
    let e = build_error(&s);
    assert_eq!(e.field(), Some("fault_handling.mode"));
    assert!(
        e.to_string().contains("`test_condition_blind_controller`"),
        "{e}"
    );
    let mut s = paper(0.1);
    s.controller = Box::new(PlainController);
    s.fault_handling.wear_levelling = Some(true);
    let e = build_error(&s);
    assert_eq!(e.field(), Some("fault_handling.wear_levelling"));
    assert!(
        e.to_string().contains("`test_condition_blind_controller`"),
        "{e}"
    );
    // An onset at or after the end of the run would never happen.
    for at in [0.1, 0.1 - 1e-10, 5.0] {
        let e = build_error(&fault(ValveFault::new(
            Path::PA,
            3,
            FaultKind::StuckClosed,
            at,
        )));
        assert_eq!(e.field(), Some("faults[0].at"), "{at}: {e}");
        assert!(e.to_string().contains("would never happen"), "{e}");
    }
    let (_, _, report) = run(&fault(ValveFault::new(
        Path::PA,
        3,
        FaultKind::StuckClosed,
        0.0999,
    )));
    assert_eq!(report.faults.len(), 1);
    // The identifier's own fields.
    let doc = r#"{"type": "flow_balance", "band": 0.9}"#;
    let mut s = with(paper(0.1), FaultMode::Identify, &[]);
    s.fault_handling.identifier = Some(serde_json::from_str(doc).unwrap());
    assert_eq!(
        build_error(&s).field(),
        Some("fault_handling.identifier.band")
    );
}

/// A scenario file lists faults as `[[faults]]` tables; they round-trip, and a scenario
/// without faults writes none.
#[test]
fn faults_in_scenario_files() {
    let text = toml::to_string(&paper(0.1)).unwrap();
    assert!(
        !text.contains("faults]]") && text.contains("[fault_handling]"),
        "{text}"
    );
    let with_faults = format!(
        "{text}\n[[faults]]\npath = \"bt\"\nvalve = 2\nkind = \"degraded\"\nflow_factor = 0.3\nat = 0.05\n"
    );
    let s: Scenario = toml::from_str(&with_faults).unwrap();
    assert_eq!(
        s.faults,
        [ValveFault {
            flow_factor: Some(0.3),
            ..ValveFault::new(Path::BT, 2, FaultKind::Degraded, 0.05)
        }]
    );
    let again: Scenario = toml::from_str(&toml::to_string(&s).unwrap()).unwrap();
    assert_eq!(again.faults, s.faults);
    let bad = with_faults.replace("\"degraded\"", "\"melted\"");
    let e = toml::from_str::<Scenario>(&bad).unwrap_err().to_string();
    assert!(e.contains("melted") && e.contains("stuck_closed"), "{e}");
    let _: ValveConditions = dh::core::faults::conditions_of(&s.faults);
}

/// The identifier is a plain function of what it observes: a clone of a fresh one, fed
/// the recorded samples of a run, reports what the run's own identifier reported, when.
#[test]
fn a_replayed_clone_identifies_as_the_run() {
    use dh::controllers::FlowBalanceConfig;
    use dh::core::{FaultIdentifier, IdentifierContext};
    let s = with(
        paper(1.0),
        FaultMode::Identify,
        &[ValveFault::new(Path::AT, 4, FaultKind::StuckOpen, 0.5)],
    );
    let (trace, _, report) = run(&s);
    assert_eq!(report.identified.len(), 1);
    let ctx = IdentifierContext {
        geometry: &s.cylinder,
        valve: &s.valve,
        sample_time: 4e-3,
        sensor_period: 1e-3,
        wear_levelling: true,
    };
    let fresh = FlowBalanceConfig::default().build_identifier(&ctx).unwrap();
    let mut replay = fresh.clone();
    for r in &trace.rows {
        replay.observe(&r.measurements(), &r.command);
    }
    assert_eq!(replay.identified(), report.identified.as_slice());
}

/// A simulation runs once: a second run would start from the first one's final state and
/// its faults would not happen again, so it is refused; a clone made before the first run
/// runs the same, bit for bit.
#[test]
fn a_simulation_runs_once() {
    let s = with(
        paper(0.6),
        FaultMode::Known,
        &[ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 0.5)],
    );
    let mut sim = s.build().unwrap();
    let mut copy = sim.clone();
    let first = sim.run().unwrap();
    let e = sim.run().expect_err("a second run");
    assert!(matches!(e, DhError::Stopped { .. }), "{e}");
    assert!(e.to_string().contains("has run already"), "{e}");
    let again = copy.run().unwrap();
    assert_eq!(format!("{first:?}"), format!("{again:?}"));
}
