//! A switching-aware N_cand search, built only from dh's public search blocks.

use dh::plugin::*;

/// The paper's N_cand search with one more term in eq 8: `switch_weight` (N) per valve
/// whose state differs from the previous command, so the choice trades force error for
/// fewer switchings (valve wear, switching losses). With `switch_weight = 0` it makes
/// exactly the choices of dh's `n_cand_search`, bit for bit. Builds a [`SwitchingNCand`].
///
/// ```toml
/// [controller]
/// type = "fib_switching_n_cand"
/// n_cand = 6
/// switch_weight = 5.0
/// [controller.search]
/// bulk_modulus_estimate = 1.5e9
/// pressure_weight = 1e4
/// force_weight = 2.0
/// estimator = { type = "heun" }
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwitchingNCandConfig {
    /// Candidates kept per side by eq 7 (>= 1). Default 6.
    #[serde(default = "six")]
    pub n_cand: usize,
    /// Cost of one valve changing state (N per valve, >= 0). Default 0.
    #[serde(default)]
    pub switch_weight: f64,
    /// The shared search settings (`B_hat`, weights, estimator). Default: the paper's.
    #[serde(default)]
    pub search: SearchSettings,
}

fn six() -> usize {
    6
}

impl SwitchingNCandConfig {
    /// Validates the description and builds the search.
    pub fn build_search(&self, ctx: &ControlContext<'_>) -> Result<SwitchingNCand> {
        check_at_least_one("n_cand", self.n_cand)?;
        check_non_negative("switch_weight", self.switch_weight)?;
        let core = self.search.build(ctx).within("search")?;
        Ok(SwitchingNCand {
            keep_a: SideSelection::for_side(self.n_cand, core.side(Chamber::A)),
            keep_b: SideSelection::for_side(self.n_cand, core.side(Chamber::B)),
            switch_weight: self.switch_weight,
            previous: ValveCommand::default(),
            core,
            switches_avoided: 0,
        })
    }
}

#[typetag::serde(name = "fib_switching_n_cand")]
impl ForceControllerConfig for SwitchingNCandConfig {
    fn build(&self, ctx: &ControlContext<'_>) -> Result<Box<dyn ForceController>> {
        Ok(Box::new(self.build_search(ctx)?))
    }
}

/// The running switching-aware search.
#[derive(Debug, Clone)]
pub struct SwitchingNCand {
    core: SearchCore,
    keep_a: SideSelection,
    keep_b: SideSelection,
    switch_weight: f64,
    previous: ValveCommand,
    /// Steps whose choice differs from the switching-blind one (a diagnostic).
    switches_avoided: u64,
}

impl SwitchingNCand {
    /// Valves of side candidate `j` of `chamber` whose state differs from `previous`.
    #[inline]
    fn changes(&self, chamber: Chamber, j: usize) -> f64 {
        let (inlet, outlet) = self.core.realised_codes(chamber, j);
        let (pi, po) = match chamber {
            Chamber::A => (self.previous.pa, self.previous.at),
            Chamber::B => (self.previous.pb, self.previous.bt),
        };
        f64::from((inlet ^ pi).count_ones() + (outlet ^ po).count_ones())
    }
}

impl ForceController for SwitchingNCand {
    fn step(&mut self, m: &Measurements, force_reference: f64, command: &mut ValveCommand) {
        let refs = self.core.references(m, force_reference);
        let (step_a, step_b) = self.core.steps(m);
        self.core
            .select(Chamber::A, &mut self.keep_a, &step_a, refs.0);
        self.core
            .select(Chamber::B, &mut self.keep_b, &step_b, refs.1);
        let w = self.switch_weight;
        let (mut best, mut pair) = (f64::INFINITY, (0, 0));
        let (mut blind, mut blind_pair) = (f64::INFINITY, (0, 0));
        for &a in self.keep_a.kept() {
            let d = force_reference - self.core.force_a(a);
            let c_a = self.core.weighted_size(Chamber::A, a);
            let s_a = w * self.changes(Chamber::A, a);
            for &b in self.keep_b.kept() {
                let f_b = self.core.force_b(b);
                let c_b = self.core.weighted_size(Chamber::B, b);
                // With w = 0 the extra terms add exactly 0.0: dh's eq 8, bit for bit.
                let j = pair_cost(d, f_b, c_a + s_a, c_b + w * self.changes(Chamber::B, b));
                if j < best || (j == best && (a, b) < pair) {
                    (best, pair) = (j, (a, b));
                }
                let j0 = pair_cost(d, f_b, c_a, c_b);
                if j0 < blind || (j0 == blind && (a, b) < blind_pair) {
                    (blind, blind_pair) = (j0, (a, b));
                }
            }
        }
        if pair != blind_pair {
            self.switches_avoided += 1;
        }
        self.core.apply(pair.0, pair.1, refs, command);
        self.previous = *command;
    }

    fn prediction(&self) -> Prediction {
        self.core.prediction()
    }

    fn diagnostics(&self) -> Diagnostics {
        vec![(
            "choices_changed_by_switching".to_owned(),
            self.switches_avoided as f64,
        )]
    }
}
