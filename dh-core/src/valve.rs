//! Valves: the `Valve` plug-in trait (one digital flow control unit, DFCU), flow paths,
//! valve commands and the flat opening tables a search scans.
//!
//! A DFCU is N on/off valves in parallel. An *opening code* is a bit mask: bit `i` set means
//! valve `i` is open. A `Valve` lists its physical valves ([`ValveElement`]) and the codes
//! worth searching; [`DfcuTable::build`] turns that once into flat per-opening tables
//! (summed coefficients per [`FlowClass`], the size `b^T u`), so a controller step never
//! looks at individual valves.

use std::fmt::Debug;

use serde::{Deserialize, Serialize};

use crate::error::{check_at_most_of, check_non_negative, check_positive, DhError, Result, Within};
use crate::flow::FlowClass;

/// The largest number of openings a single DFCU may tabulate (2^20).
///
/// Bounded by the chamber sides rather than by this table: the built-in searches pair a
/// DFCU's openings with those of the other DFCU of its chamber, at most
/// [`MAX_SIDE_CANDIDATES`](crate::control::MAX_SIDE_CANDIDATES) = 2^22 candidates, and that
/// DFCU has at least two openings (one valve), so a DFCU of more than 2^21 openings could
/// not be searched. At the limit (a 20-bit PA DFCU with a 2-bit AT one) building the
/// scenario took about 1 s of CPU and 222 MB (N_cand search) or 321 MB (exhaustive
/// search): docs/PERFORMANCE.md, "Layout limits".
pub const MAX_OPENINGS: usize = 1 << 20;
/// The largest number of valves in one DFCU: an opening code is a `u64` mask of the valves
/// open (and per-valve state is kept in fixed arrays of this size), so it cannot be raised
/// without a wider code type.
pub const MAX_VALVES: usize = 64;

/// One on/off valve of a DFCU, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveElement {
    /// Flow coefficient `K` (m^3/s per Pa^exponent).
    pub flow_coefficient: f64,
    /// Flow law class (exponent, choking ratio).
    pub class: FlowClass,
    /// Relative size `b(i)` used by the controllers' cost terms (1 for the unit valve).
    pub size: f64,
    /// Delay between a command change and the start of the motion (s). Paper: 2.5e-3.
    pub delay: f64,
    /// Duration of the linear opening or closing motion (s). Paper: 1e-3.
    pub ramp: f64,
}

impl ValveElement {
    /// Checks every field; errors name the fields (`flow_coefficient`).
    pub fn validate(&self) -> Result<()> {
        check_positive("flow_coefficient", self.flow_coefficient)?;
        self.class.validate()?;
        check_positive("size", self.size)?;
        check_non_negative("delay", self.delay)?;
        check_non_negative("ramp", self.ramp)
    }
}

/// A digital flow control unit: the valves of one flow path.
///
/// Implementations are plain descriptions (serde + typetag); tables are built from them
/// once with [`DfcuTable::build`].
#[typetag::serde(tag = "type")]
pub trait Valve: dyn_clone::DynClone + Send + Sync + Debug {
    /// The physical valves in bit order, validated. Errors name the description's own
    /// fields (`count`); the caller adds the place (`valve.pa`).
    fn elements(&self) -> Result<Vec<ValveElement>>;

    /// The distinct opening codes a controller should consider, validated.
    ///
    /// The default is every code of `elements().len()` bits (2^N), refused above
    /// [`MAX_OPENINGS`].
    fn openings(&self) -> Result<Vec<u64>> {
        let n = self.elements()?.len();
        all_codes(n)
    }
}

dyn_clone::clone_trait_object!(Valve);

/// Every opening code of `n` valves, refused with [`DhError::TooLarge`] above [`MAX_OPENINGS`].
pub fn all_codes(n: usize) -> Result<Vec<u64>> {
    if n > 20 {
        return Err(DhError::TooLarge {
            field: "openings".to_owned(),
            what: "openings".to_owned(),
            advice: String::new(),
            count: 1u128 << n.min(127),
            limit: MAX_OPENINGS as u128,
        });
    }
    Ok((0..(1u64 << n)).collect())
}

/// The four flow paths of a four-way valve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Path {
    /// Supply to chamber A.
    PA,
    /// Chamber A to tank.
    AT,
    /// Supply to chamber B.
    PB,
    /// Chamber B to tank.
    BT,
}

impl Path {
    /// All four paths in the order PA, AT, PB, BT.
    pub const ALL: [Path; 4] = [Path::PA, Path::AT, Path::PB, Path::BT];

    /// Lower-case name, as used in scenario files and column headers.
    pub fn name(self) -> &'static str {
        match self {
            Path::PA => "pa",
            Path::AT => "at",
            Path::PB => "pb",
            Path::BT => "bt",
        }
    }
}

/// One value per flow path.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerPath<T> {
    /// Supply to A.
    pub pa: T,
    /// A to tank.
    pub at: T,
    /// Supply to B.
    pub pb: T,
    /// B to tank.
    pub bt: T,
}

impl<T> PerPath<T> {
    /// Builds a value per path from a function of the path.
    pub fn from_fn(mut f: impl FnMut(Path) -> T) -> Self {
        Self {
            pa: f(Path::PA),
            at: f(Path::AT),
            pb: f(Path::PB),
            bt: f(Path::BT),
        }
    }

    /// The value of `path`.
    pub fn get(&self, path: Path) -> &T {
        match path {
            Path::PA => &self.pa,
            Path::AT => &self.at,
            Path::PB => &self.pb,
            Path::BT => &self.bt,
        }
    }

    /// The value of `path`, mutably.
    pub fn get_mut(&mut self, path: Path) -> &mut T {
        match path {
            Path::PA => &mut self.pa,
            Path::AT => &mut self.at,
            Path::PB => &mut self.pb,
            Path::BT => &mut self.bt,
        }
    }

    /// Maps every value, with its path.
    pub fn map<U>(&self, mut f: impl FnMut(Path, &T) -> U) -> PerPath<U> {
        PerPath::from_fn(|p| f(p, self.get(p)))
    }

    /// Maps every value fallibly, stopping at the first error.
    pub fn try_map<U>(&self, mut f: impl FnMut(Path, &T) -> Result<U>) -> Result<PerPath<U>> {
        Ok(PerPath {
            pa: f(Path::PA, &self.pa)?,
            at: f(Path::AT, &self.at)?,
            pb: f(Path::PB, &self.pb)?,
            bt: f(Path::BT, &self.bt)?,
        })
    }
}

/// A four-way valve: one DFCU per path. Presets live in `dh-valves`.
pub type FourWayValve = PerPath<Box<dyn Valve>>;

/// A command to the four-way valve: one opening code (bit mask) per path.
pub type ValveCommand = PerPath<u64>;

/// Flat tables of one DFCU's openings, built once from a [`Valve`].
///
/// Opening `j` has code `codes[j]`, size `sizes[j]` (`b^T u`) and, for each flow class `c`,
/// the summed coefficient `coefficients[j * classes.len() + c]` of its open valves, so that
/// its flow from X to Y is `sum_c coefficients[j, c] * classes[c].unit_flow(pX, pY)`.
#[derive(Debug, Clone, PartialEq)]
pub struct DfcuTable {
    /// The distinct flow classes of the DFCU's valves.
    pub classes: Vec<FlowClass>,
    /// Opening codes.
    pub codes: Vec<u64>,
    /// Summed coefficients, row-major `[opening][class]`.
    pub coefficients: Vec<f64>,
    /// Size `b^T u` of each opening.
    pub sizes: Vec<f64>,
    /// The valves themselves, in bit order.
    pub elements: Vec<ValveElement>,
}

impl DfcuTable {
    /// Builds the table of `valve`, validating it. Errors name the valve's fields
    /// (`openings`); the caller adds the place (`valve.pa`).
    pub fn build(valve: &dyn Valve) -> Result<Self> {
        let elements = valve.elements()?;
        if elements.is_empty() {
            return Err(DhError::InvalidConfig {
                field: String::new(),
                reason: "a DFCU needs at least one valve".to_owned(),
            });
        }
        check_at_most_of("valves", "valves", elements.len(), MAX_VALVES)?;
        for (i, e) in elements.iter().enumerate() {
            e.validate().within(&format!("valves[{i}]"))?;
        }
        let codes = valve.openings()?;
        if codes.is_empty() {
            return Err(DhError::InvalidConfig {
                field: "openings".to_owned(),
                reason: "no openings".to_owned(),
            });
        }
        check_at_most_of("openings", "openings", codes.len(), MAX_OPENINGS)?;
        let n = elements.len();
        if let Some(bad) = codes.iter().find(|&&c| n < 64 && c >> n != 0) {
            return Err(DhError::InvalidConfig {
                field: "openings".to_owned(),
                reason: format!("code {bad:#b} names a valve beyond the {n} valves"),
            });
        }
        let mut classes: Vec<FlowClass> = Vec::new();
        let class_of: Vec<usize> = elements
            .iter()
            .map(|e| match classes.iter().position(|c| *c == e.class) {
                Some(i) => i,
                None => {
                    classes.push(e.class);
                    classes.len() - 1
                }
            })
            .collect();
        let nc = classes.len();
        let mut coefficients = vec![0.0; codes.len() * nc];
        let mut sizes = vec![0.0; codes.len()];
        for (j, &code) in codes.iter().enumerate() {
            for (i, e) in elements.iter().enumerate() {
                if code >> i & 1 == 1 {
                    coefficients[j * nc + class_of[i]] += e.flow_coefficient;
                    sizes[j] += e.size;
                }
            }
        }
        Ok(Self {
            classes,
            codes,
            coefficients,
            sizes,
            elements,
        })
    }

    /// Number of openings.
    pub fn len(&self) -> usize {
        self.codes.len()
    }

    /// Whether the table has no openings (never true for a built table).
    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// Flow (m^3/s) of opening `j` from X at `p_x` to Y at `p_y`.
    #[inline]
    pub fn flow(&self, j: usize, p_x: f64, p_y: f64) -> f64 {
        let nc = self.classes.len();
        self.coefficients[j * nc..(j + 1) * nc]
            .iter()
            .zip(&self.classes)
            .map(|(k, c)| k * c.unit_flow(p_x, p_y))
            .sum()
    }

    /// Index of the opening with code `code`, if it is tabulated.
    pub fn index_of(&self, code: u64) -> Option<usize> {
        self.codes.iter().position(|&c| c == code)
    }

    /// Flow (m^3/s) from X to Y of any code, tabulated or not, summed valve by valve: the
    /// plain reference that the tables are tested against.
    pub fn code_flow(&self, code: u64, p_x: f64, p_y: f64) -> f64 {
        self.elements
            .iter()
            .enumerate()
            .filter(|(i, _)| code >> i & 1 == 1)
            .map(|(_, e)| e.flow_coefficient * e.class.unit_flow(p_x, p_y))
            .sum()
    }
}

/// The tables of all four paths of a four-way valve.
/// Errors name the path (`pa.openings`); the caller adds the place (`valve`).
pub fn build_tables(valve: &FourWayValve) -> Result<PerPath<DfcuTable>> {
    valve.try_map(|path, v| DfcuTable::build(v.as_ref()).within(path.name()))
}
