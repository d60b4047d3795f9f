//! What a custom search needs to know of the valves that realise its candidates: the
//! codes the command would name (re-selected around known faults, circulated under wear
//! levelling), not the nominal codes of the tables.

use dh_core::{Chamber, DfcuRealisation, Path};

use super::SearchCore;

impl SearchCore {
    /// The inlet and outlet codes [`apply`](Self::apply) would command now for candidate
    /// `j` of `chamber`'s side: the physical valves that realise it. Before any valve
    /// conditions or wear levelling are asked for, its nominal codes
    /// ([`SideCandidates::codes`](dh_core::SideCandidates::codes)); after
    /// [`set_conditions`](Self::set_conditions), re-coded around the faulty valves (a
    /// replacement valve for one that may not be commanded); with
    /// [`set_wear_levelling`](Self::set_wear_levelling) on, the valves the circulating
    /// assignment would open if `j` were applied next
    /// ([`DfcuRealisation::peek`]; applying another candidate first moves the rings). For
    /// a search that penalises or avoids particular physical valves. Does not allocate.
    #[inline]
    pub fn realised_codes(&self, chamber: Chamber, j: usize) -> (u64, u64) {
        let side = self.side(chamber);
        let Some(r) = self.sides.realise.as_deref() else {
            return side.codes(j);
        };
        let n_out = side.outlet.len();
        let (inlet, outlet) = match chamber {
            Chamber::A => (&r.pa, &r.at),
            Chamber::B => (&r.pb, &r.bt),
        };
        (inlet.peek(j / n_out), outlet.peek(j % n_out))
    }

    /// How `path`'s openings are realised by its valves ([`DfcuRealisation`]: the present
    /// conditions, the paper assignment's code of each opening, whether the valves
    /// circulate), once valve conditions or wear levelling have been asked for; `None`
    /// before (each opening is then realised by its nominal code). Opening `i` of the
    /// inlet path is candidate `j`'s when `i == j / n_outlet`, of the outlet path when
    /// `i == j % n_outlet`.
    pub fn realisation(&self, path: Path) -> Option<&DfcuRealisation> {
        self.sides.realise.as_deref().map(|r| r.get(path))
    }
}

#[cfg(test)]
mod tests {
    use dh_core::faults::conditions_of;
    use dh_core::{
        Chamber, ControlContext, CylinderGeometry, FaultKind, Path, ValveCommand, ValveFault,
    };

    use crate::force::SearchSettings;

    /// The codes a candidate would be commanded with are those `apply` then commands: as
    /// built, with a valve stuck closed, and circulating (where applying moves the rings).
    #[test]
    fn realised_codes_are_what_apply_commands() {
        let (geometry, valve) = (CylinderGeometry::paper(), dh_valves::paper_equal_4x16());
        let ctx = ControlContext {
            geometry: &geometry,
            valve: &valve,
            sample_time: 4e-3,
        };
        let mut core = SearchSettings::paper().build(&ctx).unwrap();
        let (na, nb) = (core.side(Chamber::A).len(), core.side(Chamber::B).len());
        let mut command = ValveCommand::default();
        let refs = (4e6, 5e6);
        let mut check = |core: &mut super::SearchCore, k: usize| {
            let (ia, ib) = ((k * 37) % na, (k * 53 + 11) % nb);
            let (a, b) = (
                core.realised_codes(Chamber::A, ia),
                core.realised_codes(Chamber::B, ib),
            );
            core.apply(ia, ib, refs, &mut command);
            assert_eq!((command.pa, command.at), a, "step {k}");
            assert_eq!((command.pb, command.bt), b, "step {k}");
            command
        };
        assert!(core.realisation(Path::PA).is_none());
        for k in 0..50 {
            let c = check(&mut core, k);
            let (ia, ib) = ((k * 37) % na, (k * 53 + 11) % nb);
            assert_eq!((c.pa, c.at), core.side(Chamber::A).codes(ia));
            assert_eq!((c.pb, c.bt), core.side(Chamber::B).codes(ib));
        }
        core.set_conditions(&conditions_of(&[ValveFault::new(
            Path::PA,
            0,
            FaultKind::StuckClosed,
            0.0,
        )]));
        let mut replaced = false;
        for k in 0..50 {
            let c = check(&mut core, k);
            assert_eq!(c.pa & 1, 0, "valve 0 of PA is stuck closed");
            replaced |= c.pa != core.side(Chamber::A).codes((k * 37) % na).0;
        }
        assert!(replaced, "some opening is realised by a replacement valve");
        core.set_wear_levelling(true);
        assert!(core.realisation(Path::PA).unwrap().rotation());
        for k in 0..200 {
            check(&mut core, k);
        }
    }
}
