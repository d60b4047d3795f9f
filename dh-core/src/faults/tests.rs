//! Tests of the realisation of openings and of the fault descriptions.

use super::*;
use crate::error::Result;
use crate::flow::FlowClass;
use crate::valve::{DfcuTable, Path};
use crate::valve::{Valve, ValveElement};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Equal(usize);

#[typetag::serde(name = "test_equal_faults")]
impl Valve for Equal {
    fn elements(&self) -> Result<Vec<ValveElement>> {
        Ok(vec![element(1.0); self.0])
    }
    fn openings(&self) -> Result<Vec<u64>> {
        Ok((0..=self.0).map(|k| (1u64 << k) - 1).collect())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Binary4;

#[typetag::serde(name = "test_binary_faults")]
impl Valve for Binary4 {
    fn elements(&self) -> Result<Vec<ValveElement>> {
        Ok((0..4).map(|i| element(f64::from(1 << i))).collect())
    }
}

fn element(scale: f64) -> ValveElement {
    ValveElement {
        flow_coefficient: scale * 1e-8,
        class: FlowClass::PAPER,
        size: scale,
        delay: 2.5e-3,
        ramp: 1e-3,
    }
}

fn fault(kind: FaultKind, valve: usize) -> DfcuConditions {
    let mut c = DfcuConditions::default();
    c.valves[valve] = ValveFault::new(Path::PA, valve, kind, 0.0).condition();
    c
}

#[test]
fn healthy_conditions_rewrite_the_table_bit_for_bit() {
    for valve in [&Equal(16) as &dyn Valve, &Binary4] {
        let mut t = DfcuTable::build(valve).unwrap();
        let built = t.clone();
        let mut r = DfcuRealisation::new(&t);
        r.set_conditions(&mut t, &DfcuConditions::default());
        assert_eq!(t, built);
        for j in 0..t.len() {
            assert_eq!(r.realise(j), t.codes[j]);
        }
    }
}

#[test]
fn equal_valves_are_re_coded_around_a_stuck_valve() {
    let mut t = DfcuTable::build(&Equal(16)).unwrap();
    let mut r = DfcuRealisation::new(&t);
    let unit = t.elements[0].flow_coefficient;
    r.set_conditions(&mut t, &fault(FaultKind::StuckClosed, 3));
    for k in 0..=16usize {
        let code = r.paper(k);
        assert_eq!(code >> 3 & 1, 0, "valve 3 is never commanded");
        assert_eq!(code.count_ones() as usize, k.min(15));
        let size = if k == 16 { DUPLICATE_SIZE } else { k as f64 };
        assert_eq!(t.sizes[k], size, "opening 16 is opening 15 again");
        assert!((t.coefficients[k] - k.min(15) as f64 * unit).abs() < 1e-20);
    }
    // Opening 5: valves 0, 1, 2, 4, 5.
    assert_eq!(r.paper(5), 0b11_0111);
    // Stuck open: in every opening's flow, never commanded.
    r.set_conditions(&mut t, &fault(FaultKind::StuckOpen, 0));
    for k in 0..=16usize {
        assert_eq!(r.paper(k) & 1, 0);
        let size = if k == 16 { DUPLICATE_SIZE } else { k as f64 };
        assert_eq!(t.sizes[k], size, "opening 16 is opening 15 again");
        let flows = (k.min(15) + 1) as f64 * unit;
        assert!((t.coefficients[k] - flows).abs() < 1e-20);
    }
}

#[test]
fn binary_valves_lose_reachable_flows() {
    let mut t = DfcuTable::build(&Binary4).unwrap();
    let mut r = DfcuRealisation::new(&t);
    let unit = t.elements[0].flow_coefficient;
    r.set_conditions(&mut t, &fault(FaultKind::StuckClosed, 3));
    for code in 0..16u64 {
        let j = code as usize;
        assert_eq!(r.paper(j), code & 0b0111);
        assert!((t.coefficients[j] - (code & 7) as f64 * unit).abs() < 1e-20);
        let size = if code < 8 {
            code as f64
        } else {
            DUPLICATE_SIZE
        };
        assert_eq!(t.sizes[j], size);
    }
    let mut c = DfcuConditions::default();
    c.valves[1] = ValveFault {
        flow_factor: Some(0.25),
        ..ValveFault::new(Path::PA, 1, FaultKind::Degraded, 0.0)
    }
    .condition();
    r.set_conditions(&mut t, &c);
    assert_eq!(r.paper(2), 2, "a degraded valve stays in use");
    assert!((t.coefficients[2] - 0.5 * unit).abs() < 1e-20);
    assert_eq!(t.sizes[2], 2.0, "the size counts the valves commanded");
}

#[test]
fn circulating_assignment_is_first_opened_first_closed() {
    let mut t = DfcuTable::build(&Equal(4)).unwrap();
    let mut r = DfcuRealisation::new(&t);
    r.set_conditions(&mut t, &DfcuConditions::default());
    r.set_rotation(true);
    // Openings 2, 1, 2, 0, 3: the counts of the paper, the valves circulating.
    let codes: Vec<u64> = [2, 1, 2, 0, 3, 1].iter().map(|&k| r.realise(k)).collect();
    assert_eq!(codes, [0b0110, 0b0100, 0b1100, 0b0000, 0b1110, 0b1000]);
    for (c, k) in codes.iter().zip([2u32, 1, 2, 0, 3, 1]) {
        assert_eq!(c.count_ones(), k);
    }
    // As many switches as the paper assignment's.
    let switches = |c: &[u64]| {
        c.windows(2)
            .map(|w| (w[0] ^ w[1]).count_ones())
            .sum::<u32>()
    };
    let paper: Vec<u64> = [2, 1, 2, 0, 3, 1]
        .iter()
        .map(|&k| (1u64 << k) - 1)
        .collect();
    assert_eq!(switches(&codes), switches(&paper));
    // A stuck valve leaves the ring; the ring restarts from the valves open now.
    assert_eq!(r.realise(2), 0b1001);
    r.set_conditions(&mut t, &fault(FaultKind::StuckClosed, 3));
    assert_eq!(r.realise(2), 0b0011, "valve 0, open before, stays open");
    assert_eq!(r.realise(3), 0b0111);
    assert_eq!(r.realise(1), 0b0100, "valve 2 opened last");
}

#[test]
fn faults_parse_and_validate() {
    let f = ValveFault::parse("pa:3:stuck_closed@1.0").unwrap();
    assert_eq!(f, ValveFault::new(Path::PA, 3, FaultKind::StuckClosed, 1.0));
    assert_eq!(f.display(), "pa:3:stuck_closed@1");
    let d = ValveFault::parse("BT:0:degraded=0.3").unwrap();
    assert_eq!((d.path, d.flow_factor(), d.at), (Path::BT, 0.3, 0.0));
    assert_eq!(ValveFault::parse("at:1:slow").unwrap().delay_factor(), 3.0);
    for bad in [
        "pa:3",
        "px:3:stuck_closed",
        "pa:x:slow",
        "pa:1:stuk",
        "pa:1:slow@x",
    ] {
        assert!(ValveFault::parse(bad).is_err(), "{bad}");
    }
    assert!(ValveFault::parse("pa:1:stuck_open=2").is_err());
    let valve = crate::valve::PerPath::from_fn(|_| Box::new(Equal(16)) as Box<dyn Valve>);
    let tables = crate::valve::build_tables(&valve).unwrap();
    // Each list is refused, the error naming the field.
    let with = |flow_factor, delay_factor, kind| ValveFault {
        flow_factor,
        delay_factor,
        ..ValveFault::new(Path::PA, 0, kind, 0.0)
    };
    let refused = [
        (
            vec![ValveFault::new(Path::PB, 16, FaultKind::Slow, 0.0)],
            "faults[0].valve",
        ),
        (
            vec![with(Some(1.0), None, FaultKind::Degraded)],
            "faults[0].flow_factor",
        ),
        (
            vec![with(None, Some(0.5), FaultKind::Slow)],
            "faults[0].delay_factor",
        ),
        (
            vec![with(Some(0.5), None, FaultKind::StuckOpen)],
            "faults[0].flow_factor",
        ),
        (
            vec![
                ValveFault::new(Path::PA, 0, FaultKind::StuckOpen, 0.0),
                ValveFault::new(Path::PA, 0, FaultKind::Slow, 1.0),
            ],
            "faults[1]",
        ),
        (
            vec![ValveFault::new(Path::PA, 0, FaultKind::StuckOpen, -1.0)],
            "faults[0].at",
        ),
    ];
    for (faults, field) in refused {
        let e = validate_faults(&faults, &tables).unwrap_err();
        assert_eq!(e.field(), Some(field), "{faults:?}");
    }
}
