//! Issue 13, sections 4 and 5, in-process: inputs that are finite but absurd are refused
//! naming the field, and messages name keys, print huge numbers with an exponent and point
//! to where the keys are listed. Each test failed before its fix.

use clap::Parser;
use dh_cli::cli::{Cli, Command};
use dh_cli::error::{exit_code, EXIT_BAD_INPUT};
use dh_cli::scenario::{load, Resolved};

/// The message of loading `name` with `sets`, which must be bad input.
fn refused(name: &str, sets: &[&str]) -> String {
    let e = load(name, sets).expect_err("refused");
    assert_eq!(exit_code(&e), EXIT_BAD_INPUT, "{e:#}");
    format!("{e:#}")
}

/// No run of 20 or more digits: numbers print with an exponent.
fn assert_short_numbers(text: &str) {
    let longest = text
        .split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0);
    assert!(longest < 20, "a {longest}-digit number in: {text}");
}

#[test]
fn the_issues_absurd_values_are_refused_naming_the_field() {
    for (set, field) in [
        ("trajectory.start=1e20", "`trajectory`"),
        ("trajectory.amplitude=0.4", "`trajectory`"),
        ("plant.initial_velocity=1e6", "`plant.initial_velocity`"),
        ("plant.supply_pressure=1e308", "`plant.supply_pressure`"),
        ("plant.initial_pressure_a=2e7", "`plant.initial_pressure_a`"),
        ("cylinder.piston_diameter=40", "`plant.integration_step`"),
        ("plant.load.force=1e20", "`plant.load`"),
        ("run.duration=1e-5", "`run.duration`"),
    ] {
        let m = refused("paper-250kg", &[set]);
        assert!(m.contains(field), "{set}: {m}");
        assert_short_numbers(&m);
    }
    // A force reference the cylinder cannot exert (12.6 kN pushing, 9.4 kN pulling).
    let m = refused("paper-force-700mpa", &["trajectory.amplitude=1e5"]);
    assert!(m.contains("`trajectory`") && m.contains("force (N)"), "{m}");
    assert!(load("paper-force-700mpa", &["trajectory.amplitude=9000"]).is_ok());
    // The longest step the piston diameter allows is named.
    let m = refused("paper-250kg", &["cylinder.piston_diameter=40"]);
    assert!(m.contains("use integration_step <= "), "{m}");
}

#[test]
fn friction_too_steep_for_the_step_is_refused() {
    // 1e20 N of Coulomb friction accelerated the piston to 2.3e10 m/s; later it was held
    // by the run's check; now the step is refused before the run, with the one that fits.
    let m = refused("paper-250kg", &["plant.friction.coulomb_force=1e20"]);
    assert!(m.contains("`plant.integration_step`"), "{m}");
    assert!(m.contains("too long for the friction law"), "{m}");
    // A 10-g piston against 10 kN ran with exit 0 and 489 % efficiency.
    let m = refused(
        "paper-250kg",
        &["plant.mass=0.01", "plant.friction.coulomb_force=1e4"],
    );
    assert!(m.contains("is 504000, above 1.5"), "{m}");
    // 100 kg with the paper's friction needs a shorter step, and runs with it.
    let m = refused("paper-250kg", &["plant.mass=100"]);
    assert!(m.contains("use integration_step <= 0.0000214 s"), "{m}");
    let r = load(
        "paper-250kg",
        &[
            "plant.mass=100",
            "plant.integration_step=2.14e-5",
            "run.duration=0.1",
        ],
    )
    .unwrap();
    dh_cli::commands::simulate::simulate(r).unwrap();
    // The paper's plant resolves its friction: the run's second guard never acts there.
    let r = load("paper-250kg", &["run.duration=1"]).unwrap();
    let done = dh_cli::commands::simulate::simulate(r).unwrap();
    assert!(done
        .diagnostics
        .plant
        .contains(&("friction_sticks".to_owned(), 0.0)));
}

#[test]
fn the_simulated_time_is_what_was_simulated() {
    // 1.5 ms with 1 ms sensors simulates 2 ms and says so.
    let r = load("paper-250kg", &["run.duration=0.0015"]).unwrap();
    let sim = r.build().unwrap();
    assert_eq!(sim.duration(), 0.002);
    let done = dh_cli::commands::simulate::simulate(r).unwrap();
    assert_eq!(done.run.simulated_s, 0.002);
    assert_eq!(done.result.trace.rows.last().unwrap().time, 0.002);
    // A whole number of periods keeps the number asked for.
    let r = load("paper-250kg", &["run.duration=0.05"]).unwrap();
    assert_eq!(r.build().unwrap().duration(), 0.05);
    let m = refused("paper-250kg", &["run.duration=0.0004"]);
    assert!(m.contains("at least one sensor period"), "{m}");
}

/// `dh bode`'s settings for `args` on its default scenario.
fn bode_config(args: &[&str]) -> anyhow::Result<dh_core::experiments::FrequencyResponseConfig> {
    let cli = Cli::try_parse_from(["dh", "bode"].iter().chain(args)).unwrap();
    let Command::Bode(a) = cli.command else {
        panic!("not bode")
    };
    let resolved = Resolved::load(&a.scenario, &[]).unwrap();
    dh_cli::commands::bode::config_of(&a, &resolved)
}

#[test]
fn bode_frequencies_stay_below_nyquist_and_amplitudes_within_reach() {
    let e = bode_config(&["--omega", "10:1e308:5"]).unwrap_err();
    let m = format!("{e:#}");
    assert_eq!(exit_code(&e), EXIT_BAD_INPUT);
    assert!(m.contains("Nyquist") && m.contains("785.4 rad/s"), "{m}");
    assert!(m.contains("1e308"), "{m}");
    assert_short_numbers(&m);
    assert!(bode_config(&["--omega", "10:780:3"]).is_ok());
    let e = bode_config(&["--amplitude", "1e308"]).unwrap_err();
    let m = format!("{e:#}");
    assert!(
        m.contains("--amplitude 1e308") && m.contains("9425 N"),
        "{m}"
    );
    // The library refuses it too, naming the grid.
    let r = Resolved::load("paper-force-1200mpa", &[]).unwrap();
    let cfg = dh_core::experiments::FrequencyResponseConfig {
        omegas: vec![100.0, 1000.0],
        ..Default::default()
    };
    let e = dh_core::experiments::frequency_response(&r.scenario, &cfg).unwrap_err();
    assert_eq!(e.field(), Some("bode.omegas"), "{e}");
}

#[test]
fn huge_numbers_print_with_an_exponent() {
    // In a validation message.
    let m = refused("paper-250kg", &["plant.mass=-1e300"]);
    assert!(m.contains("-1e300"), "{m}");
    assert_short_numbers(&m);
    // In a type error of --set.
    let m = refused("paper-250kg", &["controller.n_cand=1e300"]);
    assert_short_numbers(&m);
    // In the TOML dh writes, which reads back to the same numbers.
    let r = load(
        "paper-250kg",
        &["plant.mass=1e300", "plant.encoder_resolution=1e-300"],
    )
    .unwrap();
    let text = r.to_toml().unwrap();
    assert!(text.contains("mass = 1e300\n"), "{text}");
    assert!(text.contains("encoder_resolution = 1e-300\n"), "{text}");
    assert!(text.contains("sample_time = 0.004\n"), "{text}");
    assert_short_numbers(&text);
    let again: toml::Value = toml::from_str(&text).unwrap();
    assert_eq!(again, r.document);
    // In `dh scenario keys`.
    assert_short_numbers(&dh_cli::keys::display_value(&toml::Value::Float(1e300)));
    assert_eq!(
        dh_cli::keys::display_value(&toml::Value::Float(250.0)),
        "250.0"
    );
}

#[test]
fn messages_name_keys_not_rust_types() {
    // A plug-in slot given a number: the slot and its tags, not "dyn ForceControllerConfig".
    let m = refused("paper-250kg", &["controller=5"]);
    assert!(!m.contains("dyn "), "{m}");
    assert!(
        m.contains("`controller` table with a `type`") && m.contains("`n_cand_search`"),
        "{m}"
    );
    // A type without fields: no "(it accepts )".
    let m = refused("paper-250kg", &["plant.friction.type=none"]);
    assert!(!m.contains("accepts )"), "{m}");
    assert!(m.contains("no fields besides `type`"), "{m}");
    // A valve layout too large for the candidate tables names `valve`, a key.
    let m = refused(
        "binary-4x4-exhaustive",
        &["valve.pa.bits=12", "valve.at.bits=12"],
    );
    assert!(m.contains("invalid configuration `valve`"), "{m}");
    assert!(m.contains("`valve.pa`") && m.contains("`valve.at`"), "{m}");
    assert!(!m.contains("x valve"), "{m}");
}

#[test]
fn an_unknown_robust_key_points_to_the_robust_keys() {
    let sets = dh_cli::scenario::parse_sets(&["zzzzzzzzz=3"]).unwrap();
    let e = dh_cli::commands::robust::config(None, None, &sets, 1).unwrap_err();
    let m = format!("{e:#}");
    assert!(!m.contains("dh scenario keys"), "{m}");
    assert!(
        m.contains("keys of the robust configuration") && m.contains("`velocity_gain`"),
        "{m}"
    );
    assert!(m.contains("`kp`"), "{m}");
    // A scenario's unknown key still points to `dh scenario keys`.
    let m = refused("paper-250kg", &["zzzzzzzzz=3"]);
    assert!(m.contains("dh scenario keys"), "{m}");
}

#[test]
fn a_plant_too_stiff_for_any_step_says_so() {
    // A mass of 1e-300 kg makes the natural frequency overflow to inf: the message
    // suggested `use integration_step <= 0 s`, a step no run can take.
    for set in ["plant.mass=1e-300", "cylinder.dead_volume_a=5e-324"] {
        let m = refused("paper-250kg", &[set]);
        assert!(m.contains("`plant.integration_step`"), "{set}: {m}");
        assert!(!m.contains("<= 0 s"), "{set}: {m}");
        assert!(
            m.contains("no integration step is short enough"),
            "{set}: {m}"
        );
    }
}
