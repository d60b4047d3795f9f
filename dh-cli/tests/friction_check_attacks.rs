//! Hostile friction laws against the cylinder's build-time friction check
//! (`MAX_STEP_FRICTION`, docs/plant.md "The step must resolve the friction too"), in-process:
//! the longest step an error suggests must pass, a friction law whose force or slope is not
//! finite must be refused naming its field, and a run of a law steep only between the
//! sampled speeds must keep its energy balance sane.

mod common;
use common::{simulate_in_process, write_scenario as write};

use std::process::ExitCode;

use dh_core::{CylinderGeometry, DhError, FrictionModel, PlantContext, Result};
use dh_plants::cylinder::CylinderConfig;
use dh_valves::paper_equal_4x16;
use serde::{Deserialize, Serialize};
use toml::Table;

/// `F = viscous v + coulomb sign(v)` (0 at rest; `v` clamped to `+-viscous_until`), NaN where `nan_from <= |v|`, infinite where
/// `inf_from <= |v|`, and a jump of `jump` N at `|v| = jump_at` smoothed over `jump_width`
/// m/s (steep only between the speeds the check samples).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct HostileFriction {
    #[serde(default)]
    viscous: f64,
    #[serde(default = "never")]
    viscous_until: f64,
    #[serde(default)]
    coulomb: f64,
    #[serde(default = "never")]
    nan_from: f64,
    #[serde(default = "never")]
    inf_from: f64,
    #[serde(default)]
    jump: f64,
    #[serde(default = "never")]
    jump_at: f64,
    #[serde(default = "one")]
    jump_width: f64,
}

fn never() -> f64 {
    f64::INFINITY
}

fn one() -> f64 {
    1.0
}

#[typetag::serde(name = "a3_friction")]
impl FrictionModel for HostileFriction {
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    fn force(&self, v: f64) -> f64 {
        let s = v.abs();
        if s >= self.nan_from {
            return f64::NAN;
        }
        if s >= self.inf_from {
            return f64::INFINITY.copysign(v);
        }
        let sign = if v == 0.0 { 0.0 } else { v.signum() };
        let jump = self.jump * 0.5 * (1.0 + ((s - self.jump_at) / self.jump_width).tanh());
        self.viscous * v.clamp(-self.viscous_until, self.viscous_until)
            + (self.coulomb + jump) * sign
    }
}

fn hostile() -> HostileFriction {
    HostileFriction {
        viscous: 0.0,
        viscous_until: never(),
        coulomb: 0.0,
        nan_from: never(),
        inf_from: never(),
        jump: 0.0,
        jump_at: never(),
        jump_width: 1.0,
    }
}

fn build(c: &CylinderConfig) -> std::result::Result<(), DhError> {
    let g = CylinderGeometry::paper();
    let v = paper_equal_4x16();
    c.build_plant(&PlantContext {
        geometry: &g,
        valve: &v,
    })
    .map(|_| ())
}

/// The step an `integration_step` error suggests ("integration_step <= H s"), if any.
fn suggested(e: &DhError) -> Option<f64> {
    let text = e.to_string();
    let rest = text.split("integration_step <= ").nth(1)?;
    rest.split(' ').next()?.parse().ok()
}

/// Builds `c`; if refused for its step, the suggested step must build (or, at the least,
/// not be refused for the same reason with the same advice).
fn suggestion_passes(mut c: CylinderConfig) -> std::result::Result<(), String> {
    let Err(e) = build(&c) else { return Ok(()) };
    assert_eq!(e.field(), Some("integration_step"), "{e}");
    let Some(h) = suggested(&e) else {
        return Ok(());
    };
    c.integration_step = h;
    build(&c).map_err(|e2| {
        format!(
            "mass {:e} kg: first error `{e}`; its suggested step {h:e} s refused: `{e2}`",
            c.mass
        )
    })
}

#[test]
fn the_suggested_step_passes_at_rounding_edges() {
    // A law of slope exactly 2^23 N s/m at rest and 0 at every other sampled speed (its
    // central difference at rest is exact), and masses that put 1.5 m / c on a
    // three-digit boundary: 1.5 m / c rounded down to three digits, times c / m, may be
    // 1.5000000000000002 (e.g. 73.81975039999999 kg, 1.32e-5 s).
    let c = 8_388_608.0;
    let mut bad = Vec::new();
    for n in 100u32..1000 {
        for k in -3i64..=3 {
            let m0 = f64::from(n) * 1e-7 * c / 1.5;
            let m = f64::from_bits((m0.to_bits() as i64 + k) as u64);
            let mut cfg = CylinderConfig::paper(m);
            cfg.friction = Box::new(HostileFriction {
                viscous: c,
                viscous_until: 1e-9,
                ..hostile()
            });
            cfg.integration_step = 1e-3;
            if let Err(e) = suggestion_passes(cfg) {
                bad.push(e);
            }
        }
    }
    assert!(bad.is_empty(), "{} refused:\n{}", bad.len(), bad.join("\n"));
}

#[test]
fn the_eigenvalue_checks_suggestion_passes_the_friction_check() {
    // A 1-g piston with the paper's friction: 25 us is too long for its natural frequency,
    // and the step that check suggests must also resolve the friction.
    let mut bad = Vec::new();
    for m in [1e-3, 1e-6, 0.05] {
        if let Err(e) = suggestion_passes(CylinderConfig::paper(m)) {
            bad.push(e);
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// A friction law whose forces are finite but whose slope overflows (a sign function of a
/// huge Coulomb force): no step resolves it, it must be refused, not pass as slope 0.
#[test]
fn an_overflowing_slope_is_refused() {
    for coulomb in [1.7e308, 1e300] {
        let mut cfg = CylinderConfig::paper(250.0);
        cfg.friction = Box::new(HostileFriction {
            coulomb,
            ..hostile()
        });
        let e = build(&cfg).expect_err(&format!("coulomb {coulomb:e} passed"));
        assert_eq!(e.field(), Some("integration_step"), "{e}");
    }
    // The paper's own law at the largest Coulomb force.
    let mut doc = builtin("paper-250kg");
    doc["plant"]["friction"]
        .as_table_mut()
        .unwrap()
        .insert("coulomb_force".to_owned(), 1.7e308.into());
    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "huge-coulomb", &doc);
    let out = dir.path().join("out");
    let code = simulate_in_process(&file, &out);
    assert_eq!(code, ExitCode::from(2), "a stuck piston reported as a run");
    assert!(!out.exists());
}

/// Forces NaN or infinite at speeds the check samples: refused when built, naming the
/// friction law, rather than run into a non-finite state.
#[test]
fn a_non_finite_force_is_refused_naming_the_friction() {
    for (what, f) in [
        (
            "NaN from 0.05 m/s",
            HostileFriction {
                viscous: 100.0,
                nan_from: 0.05,
                ..hostile()
            },
        ),
        (
            "infinite from 1 m/s",
            HostileFriction {
                viscous: 100.0,
                inf_from: 1.0,
                ..hostile()
            },
        ),
        (
            "NaN at rest",
            HostileFriction {
                viscous: 100.0,
                nan_from: 0.0,
                ..hostile()
            },
        ),
    ] {
        let mut cfg = CylinderConfig::paper(250.0);
        cfg.friction = Box::new(f);
        let e = build(&cfg).expect_err(what);
        assert_eq!(e.field(), Some("friction"), "{what}: {e}");
    }
}

/// A law steep only between the sampled speeds (a 2-kN jump over 10 um/s at 0.03 m/s) passes
/// the check; its run must still keep the energy balance sane (the hold rule).
#[test]
fn a_law_steep_between_the_samples_keeps_energy_sane() {
    let mut doc = builtin("paper-250kg");
    let mut f = Table::new();
    f.insert("type".to_owned(), "a3_friction".into());
    f.insert("viscous".to_owned(), 100.0.into());
    f.insert("jump".to_owned(), 2000.0.into());
    f.insert("jump_at".to_owned(), 0.03.into());
    f.insert("jump_width".to_owned(), 1e-5.into());
    doc["plant"]
        .as_table_mut()
        .unwrap()
        .insert("friction".to_owned(), f.into());
    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "steep-between", &doc);
    let out = dir.path().join("out");
    let code = simulate_in_process(&file, &out);
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap_or_default();
    assert_eq!(code, ExitCode::SUCCESS, "{summary}");
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
    println!("{summary}");
    let eff = v["metrics"]["energy"]["efficiency"]
        .as_f64()
        .expect("an efficiency");
    assert!((0.0..=1.0).contains(&eff), "efficiency {eff}");
}

fn builtin(name: &str) -> Table {
    toml::from_str(dh_cli::scenario::builtin(name).unwrap().text).unwrap()
}
