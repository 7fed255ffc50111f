//! `[ts]`: a researcher's own T–S model as the plant (issue 18, item 0). The section holds the
//! rule matrices `A_i, B_i`, the common `C`, `B_d`, `D_f` of METHOD.md §1, the memberships of one
//! scalar premise that is a state (or its absolute value) — or of several (`premises`, the rules
//! the grid of their sets) — each premise's validity domain and an
//! optional campaign over perturbed matrices — or, with `[ts.sector]`, a model derived from the
//! equations with one premise or several (the grid of their corners, METHOD.md §11). The T–S
//! model itself is the simulated plant; the design goes through the same stages as the vehicle's (`design::design_back_end`).
//!
//! ```toml
//! [ts]
//! states = [{ name = "theta", unit = "rad" }, { name = "omega", unit = "rad/s" }]
//! inputs = [{ name = "u", unit = "N" }]
//! A = [[[0.0, 1.0], [17.29, 0.0]], [[0.0, 1.0], [9.36, 0.0]]]
//! B = [[[0.0], [-0.1765]], [[0.0], [-0.0052]]]
//! C = [[1.0, 0.0], [0.0, 1.0]]
//! Bd = [[0.0], [1.0]]
//! Df = [[0.0], [1.0]]
//! memberships = [{ kind = "sector", lo = 0.0, hi = 1.5708, upper = false },
//!                { kind = "sector", lo = 0.0, hi = 1.5708, upper = true }]
//! premise = { name = "|theta|", state = 1, abs = true, domain = [0.0, 1.5359] }
//! ```

use crate::Error;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::{Membership, RuleBase, TsModel};

/// A named signal with its unit (states, inputs, disturbances, sensors).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Named {
    /// Name in reports and trace columns.
    pub name: String,
    /// Unit in reports and trace columns.
    #[serde(default)]
    pub unit: String,
}

impl Named {
    /// `name (unit)`, or the name alone without a unit.
    pub fn column(&self) -> String {
        if self.unit.is_empty() {
            self.name.clone()
        } else {
            format!("{} ({})", self.name, self.unit)
        }
    }
}

/// The premise ξ of the memberships: a state, or its absolute value (a symmetric model such
/// as a pendulum's), valid on `domain`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PremiseSpec {
    /// Name in reports.
    pub name: String,
    /// The state it is (1-based index into `states`); with `expr`, the first state the
    /// expression uses.
    #[serde(default)]
    pub state: usize,
    /// ξ as an expression of the states (`sinc(theta)`), instead of `state` and `abs`; a
    /// `[ts.sector]` case sets it to its premise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expr: Option<String>,
    /// ξ = |x_state| instead of x_state.
    #[serde(default)]
    pub abs: bool,
    /// The premise's states are read from the fault-free sensors (they lie in the row space of
    /// `U C`, METHOD.md §6a): the observer and the controller then weigh their rules as the
    /// plant does, and the certificate needs only the matching vertices. Refused at design
    /// time when a state it uses is not measured.
    #[serde(default)]
    pub measured: bool,
    /// `[lo, hi]`: where the T–S model stands for the plant; a run whose true premise leaves
    /// it is flagged (the certificate says nothing there).
    pub domain: [f64; 2],
    /// This premise's fuzzy sets, in an entry of [`TsSection::premises`] only (one premise
    /// keeps them in [`TsSection::memberships`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub memberships: Vec<Membership>,
}

/// The premise map of a `[ts]` case (`tsmodel::PremiseMap`): ξ = x_k or |x_k|, the same map on
/// the true state (plant) and on the estimate (observer and controller, METHOD.md §4).
#[derive(Clone, Debug)]
pub struct StatePremise {
    /// 0-based state index.
    pub index: usize,
    /// Absolute value.
    pub abs: bool,
    /// ξ as an expression of the states (`premise.expr`), overriding `index` and `abs`.
    pub expr: Option<std::sync::Arc<tsmodel::interval::Expression>>,
    /// Premises 2 … p of a grid rule base: of a `[ts.sector]` case with several premises (its
    /// rules are the grid of their sector pairs), or of `[ts] premises` written by hand.
    pub more: Vec<PremiseTerm>,
}

/// One premise of a grid beyond the first: a state (or its absolute value), or an expression
/// of the states.
#[derive(Clone, Debug)]
pub enum PremiseTerm {
    /// `x_index` or `|x_index|` (0-based).
    State {
        /// 0-based state index.
        index: usize,
        /// Absolute value.
        abs: bool,
    },
    /// An expression of the states (`[ts.sector]`).
    Expr(std::sync::Arc<tsmodel::interval::Expression>),
}

impl PremiseTerm {
    /// The premise at the states `x` (NaN where an expression is undefined: no rule fires).
    #[inline]
    pub fn eval(&self, x: &[f64]) -> f64 {
        match self {
            Self::State { index, abs } => {
                if *abs {
                    x[*index].abs()
                } else {
                    x[*index]
                }
            }
            Self::Expr(e) => e.eval(x).unwrap_or(f64::NAN),
        }
    }

    /// Whether it depends on state `j` (0-based).
    pub fn uses(&self, j: usize) -> bool {
        match self {
            Self::State { index, .. } => *index == j,
            Self::Expr(e) => e.uses(j),
        }
    }
}

impl tsmodel::PremiseMap for StatePremise {
    #[inline]
    fn premise(&self, x: &[f64], _u: &[f64]) -> f64 {
        if let Some(e) = &self.expr {
            // NaN (an expression that cannot be evaluated) lets no rule fire: the run stops
            return e.eval(x).unwrap_or(f64::NAN);
        }
        let v = x[self.index];
        if self.abs {
            v.abs()
        } else {
            v
        }
    }

    #[inline]
    fn premise_count(&self) -> usize {
        1 + self.more.len()
    }

    #[inline]
    fn premises_into(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        out[0] = self.premise(x, u);
        for (o, e) in out[1..].iter_mut().zip(&self.more) {
            *o = e.eval(x);
        }
    }
}

/// `[ts.campaign]`: Monte Carlo runs of the fixed design on perturbed T–S plants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TsCampaign {
    /// Runs (`tsftc run` includes the campaign when the section is present).
    pub runs: usize,
    /// Seed.
    pub seed: u64,
    /// ρ: every entry of every simulated `A_i`, `B_i` is multiplied by `1 + ε`, ε ~ U(−ρ, ρ)
    /// drawn independently per entry (the design keeps the nominal matrices).
    pub perturbation: f64,
    /// `[lo, hi]`: the scenario's `x0` is scaled by U(lo, hi).
    pub x0_scale: [f64; 2],
    /// A run passes when its true premise stays in the validity domain and
    /// `max_k |x_k(T)| ≤ settle · max_k |x_k(0)|` (the loop has converged).
    pub settle: f64,
}

impl Default for TsCampaign {
    fn default() -> Self {
        Self {
            runs: 200,
            seed: 1,
            perturbation: 0.1,
            x0_scale: [0.5, 1.5],
            settle: 0.05,
        }
    }
}

/// The `[ts]` section as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TsSection {
    /// Where the matrices come from, for the report.
    #[serde(default)]
    pub source: String,
    /// States, one per row of `A_i`.
    pub states: Vec<Named>,
    /// Controlled inputs, one per column of `B_i`.
    pub inputs: Vec<Named>,
    /// Disturbances, one per column of `B_d` (absent: `d1`, `d2`, … without unit).
    #[serde(default)]
    pub disturbances: Vec<Named>,
    /// Sensors, one per row of `C` (absent: `y1`, `y2`, …).
    #[serde(default)]
    pub sensors: Vec<Named>,
    /// `A_i`, one `n × n` matrix per rule, rows first (derived with `[ts.sector]`).
    #[serde(rename = "A", default)]
    pub a: Vec<Vec<Vec<f64>>>,
    /// `B_i`, one `n × m` matrix per rule (derived with `[ts.sector]`).
    #[serde(rename = "B", default)]
    pub b: Vec<Vec<Vec<f64>>>,
    /// `C`: one `p × n` matrix common to every rule, or one per rule (a sensor whose map
    /// depends on the premise, METHOD.md §3d, §6b), in the order of `A`.
    #[serde(rename = "C", deserialize_with = "output_maps")]
    pub c: OutputMaps,
    /// `B_d`, `n × n_d`.
    #[serde(rename = "Bd")]
    pub bd: Vec<Vec<f64>>,
    /// `D_f`, `p × s`, full column rank.
    #[serde(rename = "Df")]
    pub df: Vec<Vec<f64>>,
    /// One membership per rule, of the premise (derived with `[ts.sector]`; empty for a grid
    /// of several premises, whose sets are in [`TsSection::grid`]).
    #[serde(default)]
    pub memberships: Vec<Membership>,
    /// The premise (derived with `[ts.sector]`).
    #[serde(default)]
    pub premise: PremiseSpec,
    /// Several premises written by hand instead of `premise` and `memberships`, each with its
    /// own `memberships`: the rules are the grid of their sets (`tsmodel::RuleBase::grid`),
    /// premise 1 varying fastest, so `A` and `B` hold Π r_k matrices in that order (Tanaka &
    /// Wang 2001, §2.2). Moved into `premise` and [`TsSection::grid`] when the case is read.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub premises: Vec<PremiseSpec>,
    /// `premises` has been moved into `premise` and [`TsSection::grid`] (they stay as written,
    /// so a campaign's case fingerprint covers every premise and set).
    #[serde(skip)]
    pub premises_derived: bool,
    /// The T–S model built from the plant's quasi-LPV form by sector nonlinearity (METHOD.md
    /// §11) instead of `A`, `B`, `memberships` and `premise`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sector: Option<TsSector>,
    /// What the sector construction proved and checked (set by [`TsSection::derive_sector`]).
    #[serde(skip)]
    pub sector_summary: Option<SectorSummary>,
    /// Every premise of a grid with its fuzzy sets (set by [`TsSection::derive_sector`] for a
    /// `[ts.sector]` case with several premises, by [`TsSection::derive_grid`] for `premises`
    /// written by hand; `premise` is premise 1): the rules are the grid of the sets
    /// (`tsmodel::RuleBase::grid`). Empty for one premise.
    #[serde(skip)]
    pub grid: Vec<(PremiseSpec, Vec<Membership>)>,
    /// The rules' `A_k`, `B_k` by linearising `[ts.equations]` at one operating point per
    /// membership (METHOD.md §11b) instead of writing `A` and `B`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linearization: Option<TsLinearization>,
    /// What the linearisation computed (set by [`TsSection::derive_linearization`]).
    #[serde(skip)]
    pub linearization_summary: Option<LinearizationSummary>,
    /// Campaign over perturbed matrices; absent: `tsftc run` runs none.
    #[serde(default)]
    pub campaign: Option<TsCampaign>,
    /// The plant's nonlinear dynamics as expressions; present: the simulations run on them
    /// (unless `[simulation] plant = "ts"`) and the campaign perturbs their parameters.
    #[serde(default)]
    pub equations: Option<TsEquations>,
}

/// `C` as written (METHOD.md §3d): one map for every rule, or one per rule.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum OutputMaps {
    /// `y = C x + D_f f`.
    Common(Vec<Vec<f64>>),
    /// `y = Σ_i μ_i C_i x + D_f f`, one `C_i` per rule.
    PerRule(Vec<Vec<Vec<f64>>>),
}

/// `C` as one `p × n` matrix or a list of them, told apart by nesting (a NaN is kept, to be
/// named as not finite where the matrix is checked).
fn output_maps<'de, D: serde::Deserializer<'de>>(d: D) -> Result<OutputMaps, D::Error> {
    use serde::de::Error as _;
    fn numbers<E: serde::de::Error>(entries: Vec<Nested>, what: &str) -> Result<Vec<f64>, E> {
        entries
            .into_iter()
            .map(|e| match e {
                Nested::Number(v) => Ok(v),
                Nested::List(_) => Err(E::custom(format!(
                    "{what}: expected a row of numbers, got a list nested deeper"
                ))),
            })
            .collect()
    }
    fn rows<E: serde::de::Error>(rows: Vec<Nested>, what: &str) -> Result<Vec<Vec<f64>>, E> {
        rows.into_iter()
            .enumerate()
            .map(|(i, row)| match row {
                Nested::List(entries) => numbers(entries, &format!("{what} row {}", i + 1)),
                Nested::Number(_) => Err(E::custom(format!(
                    "{what}: expected a matrix, a list of rows, got a number where row {} belongs",
                    i + 1
                ))),
            })
            .collect()
    }
    let top: Vec<Nested> = Vec::deserialize(d)?;
    // a list of matrices: some entry is a list of lists (so `[[], [[1, 0]]]` is two matrices,
    // the first one empty, and is refused naming C[1])
    let matrix =
        |e: &Nested| matches!(e, Nested::List(r) if matches!(r.first(), Some(Nested::List(_))));
    let row =
        |e: &Nested| matches!(e, Nested::List(r) if matches!(r.first(), Some(Nested::Number(_))));
    let per_rule = top.iter().any(matrix);
    if let (true, Some(r)) = (per_rule, top.iter().position(row)) {
        let m = top.iter().position(matrix).unwrap_or_default();
        return Err(D::Error::custom(format!(
            "C mixes rows and matrices: entry {} is a row of numbers, entry {} a matrix (a list of rows); write one p × n matrix, or one matrix per rule",
            r + 1,
            m + 1
        )));
    }
    if !per_rule {
        return rows(top, "C").map(OutputMaps::Common);
    }
    top.into_iter()
        .enumerate()
        .map(|(k, m)| match m {
            Nested::List(r) => rows(r, &format!("C[{}]", k + 1)),
            Nested::Number(_) => Err(D::Error::custom(format!(
                "C[{}]: expected a matrix, got a number",
                k + 1
            ))),
        })
        .collect::<Result<_, _>>()
        .map(OutputMaps::PerRule)
}

/// A number or a list of them, nested to any depth (to tell a matrix from a list of
/// matrices without losing a NaN, which a generic value type would turn into null).
enum Nested {
    Number(f64),
    List(Vec<Nested>),
}

impl<'de> Deserialize<'de> for Nested {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Nested;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or a list")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Nested, E> {
                Ok(Nested::Number(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Nested, E> {
                Ok(Nested::Number(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Nested, E> {
                Ok(Nested::Number(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Nested, A::Error> {
                let mut items = Vec::new();
                while let Some(item) = seq.next_element()? {
                    items.push(item);
                }
                Ok(Nested::List(items))
            }
        }
        d.deserialize_any(Visit)
    }
}

/// `[ts.equations]`: `ẋ_i = dx[i]` written in the names of the states, inputs, disturbances
/// and parameters (exmex, the engine of the scenario's formulas: the same functions, constants
/// and operators).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TsEquations {
    /// Named constants (`g = 9.8`).
    #[serde(default)]
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// One expression per state.
    pub dx: Vec<String>,
}

/// `[ts.sector]`: the plant in quasi-LPV form `ẋ = A(z) x + B(z) u + B_d d` with premises
/// `z_k = φ_k(x)` (one, or up to six) on a box of the states (METHOD.md §11). Every formula may
/// use the parameters of `[ts.equations]`, which the section requires: the construction is
/// checked against them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TsSector {
    /// The premise: `{ name, expr }`, an expression of the states (one premise: 2 rules).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub premise: Option<SectorPremise>,
    /// Several premises instead of `premise`: `[{ name, expr }, …]` (at most 6); the rules are
    /// the `2^p` corners of their bounds (Tanaka & Wang 2001, §2.2), premise 1 varying fastest.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub premises: Vec<SectorPremise>,
    /// The validity region: `[lo, hi]` per state, containing the equilibrium 0.
    pub region: Vec<[f64; 2]>,
    /// `A(z)`: n × n expressions of the premise and the parameters.
    #[serde(rename = "A")]
    pub a: Vec<Vec<String>>,
    /// `B(z)`: n × m expressions of the premise and the parameters.
    #[serde(rename = "B")]
    pub b: Vec<Vec<String>>,
    /// `|u_k| ≤ u_max` on the exactness samples and in the membership-rate bound.
    #[serde(default = "default_u_max")]
    pub u_max: f64,
}

fn default_u_max() -> f64 {
    1.0
}

impl TsSector {
    /// The premises, `premise` or `premises` (exactly one of them given).
    ///
    /// # Errors
    /// A sentence saying which keys are wrong.
    pub fn premise_list(&self) -> Result<Vec<SectorPremise>, String> {
        match (&self.premise, self.premises.is_empty()) {
            (Some(p), true) => Ok(vec![p.clone()]),
            (None, false) => Ok(self.premises.clone()),
            (Some(_), false) => Err("give premise (one) or premises (several), not both".into()),
            (None, true) => {
                Err("needs premise = { name, expr } or premises = [{ name, expr }, …]".into())
            }
        }
    }
}

/// The premise of `[ts.sector]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectorPremise {
    /// Its name (used in `A(z)` and `B(z)`).
    pub name: String,
    /// `φ(x)`.
    pub expr: String,
    /// Read from the fault-free sensors (as `PremiseSpec::measured`, METHOD.md §6a).
    #[serde(default)]
    pub measured: bool,
}

/// What the sector construction of a `[ts.sector]` case proved and checked.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SectorSummary {
    /// Proven bounds `[z̲, z̄]` of the (first) premise on the region (interval arithmetic).
    pub premise_bounds: [f64; 2],
    /// Every premise with its proven bounds, in rule order (one entry for one premise).
    pub premises: Vec<(String, [f64; 2])>,
    /// The region.
    pub region: Vec<[f64; 2]>,
    /// Worst `|f − A(z)x − B(z)u| / (1 + |f|)` on the samples (the rewriting).
    pub rewrite_error: f64,
    /// Worst `|A(z)x + B(z)u − Σ h_c (A_c x + B_c u)| / (1 + |f|)` (affinity in z).
    pub affine_error: f64,
    /// Worst `|f − Σ μ_c(z(x)) (A_c x + B_c u)| / (1 + |f|)` of the model as the design and the
    /// simulations use it (`[ts]`'s rule matrices, rule base and premise map, evaluated as
    /// `sim::run::TsPlant` does) against `[ts.equations]`, on samples of the region: checks
    /// the translation of the construction (the rule order of a grid above all), independently
    /// of `tsmodel::sector`'s own weights.
    pub assembled_error: f64,
    /// Samples of the check (plus the region's corners).
    pub samples: usize,
    /// `|ḣ_c| ≤ φ` on the region for `|u| ≤ u_max` and d = 0 (1/s), or why there is none.
    pub membership_rate_bound: Result<f64, String>,
}

/// `[ts.linearization]`: one operating point per membership (a state vector, in deviation from
/// the equilibrium, with `u = 0`), each at its membership's peak; the rule there is the
/// equations' linearisation through the point (METHOD.md §11b; Teixeira & Żak 1999).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TsLinearization {
    /// `x_k`, one per membership, in the order of `memberships`.
    pub points: Vec<Vec<f64>>,
    /// Optional box `[lo, hi]` per state where the model stands for the plant: the report
    /// states the model's distance from the equations on it, and runs that leave it are
    /// flagged. Empty: the premise's domain alone.
    #[serde(default)]
    pub region: Vec<[f64; 2]>,
}

/// What the linearisation of a `[ts.linearization]` case computed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LinearizationSummary {
    /// The operating points.
    pub points: Vec<Vec<f64>>,
    /// The region (empty: none given).
    pub region: Vec<[f64; 2]>,
    /// Per point, `‖f(x_k, 0) − J_k x_k‖_∞`: the offset a plain Jacobian rule would drop,
    /// which the Teixeira–Żak correction puts back.
    pub dropped_offsets: Vec<f64>,
}

/// Largest relative mismatch a sector construction may have on its samples.
pub const SECTOR_TOLERANCE: f64 = 1e-10;

/// The nonlinear plant of `[ts.equations]` as a `sim::run::Plant`: the expressions compiled once
/// by `tsmodel::interval::Expression`, the engine of `[ts.sector]` and `[ts.linearization]`, so
/// the plant simulated and the plant the T–S model was derived from are the same text read by
/// the same parser with the same functions.
#[derive(Clone, Debug)]
pub struct EquationPlant {
    /// One expression per state over `[x; u; d; parameters]`.
    rhs: Vec<tsmodel::interval::Expression>,
    /// Parameter names, in the order of `parameters`.
    pub names: Vec<String>,
    /// Parameter values (a campaign perturbs them).
    pub parameters: Vec<f64>,
    n: usize,
    m: usize,
    nd: usize,
}

/// Variables `[x; u; d; parameters]` an equation plant evaluates without allocating.
const STACK_VARIABLES: usize = 64;

impl sim::run::Plant for EquationPlant {
    fn n(&self) -> usize {
        self.n
    }
    /// `ẋ_i = dx[i](x, u, d, p)`; NaN when an expression cannot be evaluated (the run then
    /// stops as diverged at the next evaluation).
    fn derivative(&self, x: &[f64], u: &[f64], d: &[f64], dx: &mut [f64]) {
        let total = self.n + self.m + self.nd + self.parameters.len();
        let mut stack = [0.0f64; STACK_VARIABLES];
        let mut heap = Vec::new();
        let all: &mut [f64] = if total <= STACK_VARIABLES {
            &mut stack[..total]
        } else {
            heap.resize(total, 0.0);
            &mut heap
        };
        let (xs, rest) = all.split_at_mut(self.n);
        let (us, rest) = rest.split_at_mut(self.m);
        let (ds, ps) = rest.split_at_mut(self.nd);
        xs.copy_from_slice(&x[..self.n]);
        us.copy_from_slice(&u[..self.m]);
        ds.copy_from_slice(&d[..self.nd]);
        ps.copy_from_slice(&self.parameters);
        for (out, r) in dx.iter_mut().zip(&self.rhs) {
            *out = r.eval(all).unwrap_or(f64::NAN);
        }
    }
}

/// [`Error::Input`] of a derived `[ts.*]` section: `origin: [section] key: what` (no key: the
/// section itself).
fn section_error(origin: &str, section: &str, key: &str, what: String) -> Error {
    let key = if key.is_empty() {
        String::new()
    } else {
        format!(" {key}")
    };
    Error::Input(format!("{origin}: [{section}]{key}: {what}"))
}

/// A matrix as rows, the form `[ts]` writes `A_i` and `B_i` in.
fn matrix_rows(mat: &DMatrix<f64>) -> Vec<Vec<f64>> {
    mat.row_iter()
        .map(|r| r.iter().copied().collect())
        .collect()
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

fn err(origin: &str, key: &str, what: impl std::fmt::Display) -> Error {
    Error::Input(format!("{origin}: [ts] {key}: {what}"))
}

/// A matrix from rows, checked: every row as long as the first, finite numbers; `key` names
/// it in messages (`A[2]`).
fn matrix(origin: &str, key: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>, Error> {
    if rows.is_empty() || rows[0].is_empty() {
        return Err(err(origin, key, "empty matrix"));
    }
    let cols = rows[0].len();
    for (i, row) in rows.iter().enumerate() {
        if row.len() != cols {
            return Err(err(
                origin,
                key,
                format!("row {} has {} entries, row 1 has {cols}", i + 1, row.len()),
            ));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(err(
                origin,
                key,
                format!("entry ({}, {}) is not a finite number", i + 1, j + 1),
            ));
        }
    }
    Ok(DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j]))
}

/// Largest number of rules of a `[ts]` model (a `[ts.sector]` case: 2^p ≤ this, p ≤ 6).
pub const MAX_TS_RULES: usize = 64;

/// Largest number of premises of a grid written by hand (`[ts] premises`): as many as
/// `[ts.sector]` takes (two sets each fill [`MAX_TS_RULES`]).
pub const MAX_TS_PREMISES: usize = 6;

/// Pieces of the validity domain in the coverage proof of [`TsSection::model`].
const COVER_PIECES: usize = 4096;

/// The checks of one premise written in `[ts]` (`key` names it): a state in range (a premise
/// expression only from `[ts.sector]`), a finite domain, never negative for |x|.
fn check_premise(
    origin: &str,
    key: &str,
    p: &PremiseSpec,
    n: usize,
    from_sector: bool,
) -> Result<(), Error> {
    if !p.memberships.is_empty() {
        return Err(err(
            origin,
            &format!("{key}.memberships"),
            "the sets of one premise are [ts] memberships; per-premise sets belong in premises = [...]",
        ));
    }
    if p.expr.is_some() && !from_sector {
        return Err(err(
            origin,
            &format!("{key}.expr"),
            "is set by [ts.sector] (a premise proven on its region); a premise written by hand is a state (state, abs)",
        ));
    }
    if p.state == 0 || p.state > n {
        return Err(err(
            origin,
            &format!("{key}.state"),
            format!("{} is out of range: the states are 1 to {n}", p.state),
        ));
    }
    let [lo, hi] = p.domain;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(err(
            origin,
            &format!("{key}.domain"),
            format!("needs finite lo < hi, got [{lo}, {hi}]"),
        ));
    }
    if p.abs && lo < 0.0 {
        return Err(err(
            origin,
            &format!("{key}.domain"),
            format!(
                "ξ = |x_{}| is never negative, but the domain starts at {lo}",
                p.state
            ),
        ));
    }
    Ok(())
}

/// Proves that `sets` cover `[lo, hi]`: on each of [`COVER_PIECES`] pieces the sum of the
/// grades' lower bounds (exact for quasi-concave grades, `Membership::range_on`) is positive,
/// so some rule fires at every premise value there.
fn prove_cover(
    origin: &str,
    key: &str,
    sets: &[Membership],
    [lo, hi]: [f64; 2],
) -> Result<(), Error> {
    if sets.is_empty() {
        return Err(err(origin, key, "no fuzzy sets"));
    }
    let width = (hi - lo) / COVER_PIECES as f64;
    for k in 0..COVER_PIECES {
        let (xa, xb) = (lo + width * k as f64, lo + width * (k + 1) as f64);
        let lower: f64 = sets.iter().map(|m| m.range_on(xa, xb)[0]).sum();
        // NaN (an undefined grade) counts as not covered
        if lower.is_nan() || lower <= 0.0 {
            return Err(err(
                origin,
                key,
                format!(
                    "do not cover the premise domain [{lo}, {hi}]: no rule is proven to fire on [{xa:.6}, {xb:.6}] (every grade can be 0 there)"
                ),
            ));
        }
    }
    Ok(())
}

impl TsSection {
    /// The per-rule output maps `C_i` (METHOD.md §3d), checked: one per rule of `A`, all of one
    /// shape, finite; `None` for one common `C`.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts] C[k]` and the reason.
    pub fn rule_output_maps(&self, origin: &str) -> Result<Option<Vec<DMatrix<f64>>>, Error> {
        let OutputMaps::PerRule(list) = &self.c else {
            return Ok(None);
        };
        let r = self.a.len();
        if list.len() != r {
            return Err(err(
                origin,
                "C",
                format!(
                    "{} matrices for the {r} rules of A (one C_i per rule, or one C for all)",
                    list.len()
                ),
            ));
        }
        // the certificate over every pair of true and estimated maps has r⁵ vertices here (the
        // plant's vertices are its rules, METHOD.md §6b)
        let vertices = r.saturating_pow(5);
        if vertices > synth::validate::MAX_LOOP_VERTICES {
            return Err(err(
                origin,
                "C",
                format!(
                    "one map per rule for {r} rules: its certificate would have {r}⁵ = {vertices} vertices, at most {} are supported (5 rules)",
                    synth::validate::MAX_LOOP_VERTICES
                ),
            ));
        }
        let maps: Vec<DMatrix<f64>> = (list.iter().enumerate())
            .map(|(i, m)| matrix(origin, &format!("C[{}]", i + 1), m))
            .collect::<Result<_, _>>()?;
        if let Some(k) = maps.iter().position(|m| m.shape() != maps[0].shape()) {
            return Err(err(
                origin,
                &format!("C[{}]", k + 1),
                format!(
                    "is {}×{}, C[1] is {}×{}",
                    maps[k].nrows(),
                    maps[k].ncols(),
                    maps[0].nrows(),
                    maps[0].ncols()
                ),
            ));
        }
        Ok(Some(maps))
    }

    /// The model's `C`: the common map, or with per-rule maps their mean, the reference map of
    /// METHOD.md §3d (it fixes the observer's E; any choice is exact, the mean keeps the
    /// mismatches C_i − C it leaves small).
    fn reference_output_map(&self, origin: &str, rules: usize) -> Result<DMatrix<f64>, Error> {
        match &self.c {
            OutputMaps::Common(rows) => matrix(origin, "C", rows),
            OutputMaps::PerRule(_) => {
                let maps = self.rule_output_maps(origin)?.unwrap_or_default();
                let sum = maps.iter().skip(1).fold(maps[0].clone(), |acc, m| acc + m);
                Ok(sum / rules as f64)
            }
        }
    }

    /// The T–S model, every shape and number checked against the others, and the memberships
    /// proven to cover the premise domain (on each of 4096 pieces of it the sum of the grades'
    /// lower bounds, exact for quasi-concave grades (`Membership::range_on`), is positive: some
    /// rule fires at every premise value in the domain, so the weights are defined there).
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts]`, the key and the reason.
    pub fn model(&self, origin: &str) -> Result<TsModel, Error> {
        let r = self.a.len();
        if r == 0 {
            return Err(err(origin, "A", "no rule matrices"));
        }
        if self.b.len() != r {
            return Err(err(
                origin,
                "B",
                format!("{} matrices for the {r} rules of A", self.b.len()),
            ));
        }
        if self.grid.is_empty() && self.memberships.len() != r {
            return Err(err(
                origin,
                "memberships",
                format!(
                    "{} memberships for the {r} rules of A",
                    self.memberships.len()
                ),
            ));
        }
        let a: Vec<DMatrix<f64>> = (self.a.iter().enumerate())
            .map(|(i, m)| matrix(origin, &format!("A[{}]", i + 1), m))
            .collect::<Result<_, _>>()?;
        let b: Vec<DMatrix<f64>> = (self.b.iter().enumerate())
            .map(|(i, m)| matrix(origin, &format!("B[{}]", i + 1), m))
            .collect::<Result<_, _>>()?;
        let c = self.reference_output_map(origin, r)?;
        let bd = matrix(origin, "Bd", &self.bd)?;
        let df = matrix(origin, "Df", &self.df)?;
        let n = self.states.len();
        if a[0].nrows() != n {
            return Err(err(
                origin,
                "A[1]",
                format!(
                    "is {}×{}, expected {n}×{n} for the {n} states",
                    a[0].nrows(),
                    a[0].ncols()
                ),
            ));
        }
        if b[0].ncols() != self.inputs.len() {
            return Err(err(
                origin,
                "B[1]",
                format!(
                    "has {} columns for the {} inputs",
                    b[0].ncols(),
                    self.inputs.len()
                ),
            ));
        }
        if !self.disturbances.is_empty() && bd.ncols() != self.disturbances.len() {
            return Err(err(
                origin,
                "Bd",
                format!(
                    "has {} columns for the {} disturbances",
                    bd.ncols(),
                    self.disturbances.len()
                ),
            ));
        }
        if !self.sensors.is_empty() && c.nrows() != self.sensors.len() {
            return Err(err(
                origin,
                "C",
                format!(
                    "has {} rows for the {} sensors",
                    c.nrows(),
                    self.sensors.len()
                ),
            ));
        }
        if n > 64 || r > MAX_TS_RULES || c.nrows() > 64 || b[0].ncols() > 64 {
            return Err(err(
                origin,
                "A",
                format!("at most 64 states, inputs and sensors and {MAX_TS_RULES} rules"),
            ));
        }
        if self.grid.is_empty() {
            check_premise(
                origin,
                "premise",
                &self.premise,
                n,
                self.sector_summary.is_some(),
            )?;
            prove_cover(
                origin,
                "memberships",
                &self.memberships,
                self.premise.domain,
            )?;
            let rules = RuleBase::new(self.memberships.clone())
                .map_err(|e| err(origin, "memberships", e))?;
            return TsModel::new(a, b, c, bd, df, rules).map_err(|e| err(origin, "model", e));
        }
        // a grid: every premise's sets cover its domain, so some rule fires wherever every
        // premise is in its domain (the weights are products of the premises' grades)
        for (k, (spec, sets)) in self.grid.iter().enumerate() {
            let key = format!("premises[{}]", k + 1);
            check_premise(origin, &key, spec, n, self.sector_summary.is_some())?;
            prove_cover(origin, &format!("{key}.memberships"), sets, spec.domain)?;
        }
        let rules = RuleBase::grid(self.grid.iter().map(|(_, sets)| sets.clone()).collect())
            .map_err(|e| err(origin, "premises", e))?;
        if rules.rules() != r {
            return Err(err(
                origin,
                "A",
                format!(
                    "{r} rule matrices for the {} rules of the premises' grid ({}, premise 1 varying fastest)",
                    rules.rules(),
                    self.grid.iter().map(|(_, sets)| sets.len().to_string()).collect::<Vec<_>>().join(" × ")
                ),
            ));
        }
        TsModel::new(a, b, c, bd, df, rules).map_err(|e| err(origin, "model", e))
    }

    /// The plant of `[ts.equations]`, compiled and checked: one expression per state, every
    /// name a state, input, disturbance or parameter (identifiers, each once), the parameters
    /// finite, and every expression finite at the operating point x = 0, u = 0, d = 0; `None`
    /// without the section.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts.equations]`, the expression and the symbol.
    pub fn equation_plant(&self, origin: &str) -> Result<Option<EquationPlant>, Error> {
        let Some(eq) = &self.equations else {
            return Ok(None);
        };
        let e = |key: &str, what: String| {
            Error::Input(format!("{origin}: [ts.equations] {key}: {what}"))
        };
        let (n, m) = (self.states.len(), self.inputs.len());
        let nd = self.bd.first().map_or(0, Vec::len);
        if eq.dx.len() != n {
            return Err(e(
                "dx",
                format!("{} expressions for the {n} states", eq.dx.len()),
            ));
        }
        let dist = self.disturbance_names(nd);
        let names: Vec<(&str, &str)> = (self.states.iter().map(|s| (s.name.as_str(), "state")))
            .chain(self.inputs.iter().map(|s| (s.name.as_str(), "input")))
            .chain(dist.iter().map(|s| (s.name.as_str(), "disturbance")))
            .chain(eq.parameters.keys().map(|k| (k.as_str(), "parameter")))
            .collect();
        for (i, (name, kind)) in names.iter().enumerate() {
            if !is_identifier(name) {
                return Err(e(
                    "names",
                    format!("the {kind} '{name}' is not a name an expression can use (letters, digits, _)"),
                ));
            }
            if names[..i].iter().any(|(other, _)| other == name) {
                return Err(e("names", format!("'{name}' names two things")));
            }
        }
        for (k, v) in &eq.parameters {
            if !v.is_finite() {
                return Err(e(&format!("parameters.{k}"), format!("{v} is not finite")));
            }
        }
        let mut rhs = Vec::new();
        for (i, text) in eq.dx.iter().enumerate() {
            let key = format!("dx[{}]", i + 1);
            if text.chars().count() > sim::signal::MAX_FORMULA_CHARS {
                return Err(e(
                    &key,
                    format!("longer than {} characters", sim::signal::MAX_FORMULA_CHARS),
                ));
            }
            let all: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
            let expr = tsmodel::interval::Expression::parse("dx", text, &all)
                .map_err(|er| e(&key, er.to_string()))?;
            rhs.push(expr);
        }
        let plant = EquationPlant {
            rhs,
            names: eq.parameters.keys().cloned().collect(),
            parameters: eq.parameters.values().copied().collect(),
            n,
            m,
            nd,
        };
        let mut dx = vec![0.0; n];
        sim::run::Plant::derivative(
            &plant,
            &vec![0.0; n],
            &vec![0.0; m],
            &vec![0.0; nd],
            &mut dx,
        );
        if let Some(i) = dx.iter().position(|v| !v.is_finite()) {
            return Err(e(
                &format!("dx[{}]", i + 1),
                format!("'{}' is not finite at the operating point x = 0, u = 0, d = 0 (a division by zero?)", eq.dx[i]),
            ));
        }
        Ok(Some(plant))
    }

    /// The premise map.
    ///
    /// # Errors
    /// [`Error::Input`] when `premise.expr` does not parse over the state names.
    pub fn premise_map(&self, origin: &str) -> Result<StatePremise, Error> {
        let expr = match &self.premise.expr {
            Some(text) => {
                let names: Vec<&str> = self.states.iter().map(|s| s.name.as_str()).collect();
                let e = tsmodel::interval::Expression::parse("premise", text, &names)
                    .map_err(|e| err(origin, "premise.expr", e))?;
                Some(std::sync::Arc::new(e))
            }
            None => None,
        };
        let names: Vec<&str> = self.states.iter().map(|s| s.name.as_str()).collect();
        let more = (self.grid.iter().skip(1))
            .map(|(spec, _)| match spec.expr.as_deref() {
                Some(text) => tsmodel::interval::Expression::parse("premise", text, &names)
                    .map(|e| PremiseTerm::Expr(std::sync::Arc::new(e)))
                    .map_err(|e| err(origin, "premise.expr", e)),
                None => Ok(PremiseTerm::State {
                    index: spec.state.saturating_sub(1),
                    abs: spec.abs,
                }),
            })
            .collect::<Result<_, _>>()?;
        Ok(StatePremise {
            index: self.premise.state.saturating_sub(1),
            abs: self.premise.abs,
            expr,
            more,
        })
    }

    /// `[ts] premises` written by hand: moves them into `premise` (premise 1) and
    /// [`TsSection::grid`] (every premise with its sets), or, for a single entry, into `premise`
    /// and `memberships`. [`TsSection::model`] then checks each premise and proves its cover.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts] premises`: given with `premise`, `memberships`,
    /// `[ts.sector]` or `[ts.linearization]`; an entry without sets; more than 64 rules; a mix
    /// of measured and estimated premises.
    pub fn derive_grid(&mut self, origin: &str) -> Result<(), Error> {
        if self.premises.is_empty() || self.premises_derived {
            return Ok(());
        }
        if self.premise != PremiseSpec::default() || !self.memberships.is_empty() {
            return Err(err(
                origin,
                "premises",
                "give premise and memberships (one premise) or premises (several, each with its memberships), not both",
            ));
        }
        if self.sector.is_some() || self.linearization.is_some() {
            return Err(err(
                origin,
                "premises",
                "[ts.sector] derives its own premises, and [ts.linearization] takes one premise",
            ));
        }
        if self.premises.len() > MAX_TS_PREMISES {
            return Err(err(
                origin,
                "premises",
                format!(
                    "{} premises: at most {MAX_TS_PREMISES} (a [ts] model has at most {MAX_TS_RULES} rules, and the certificate's vertices grow as the cube of the rules)",
                    self.premises.len()
                ),
            ));
        }
        // an entry as premise and sets
        let split = |p: &PremiseSpec| {
            let sets = p.memberships.clone();
            let spec = PremiseSpec {
                memberships: Vec::new(),
                ..p.clone()
            };
            (spec, sets)
        };
        let n = self.states.len();
        let mut rules = 1usize;
        for (k, p) in self.premises.iter().enumerate() {
            let key = format!("premises[{}]", k + 1);
            if p.memberships.is_empty() {
                return Err(err(
                    origin,
                    &format!("{key}.memberships"),
                    "each premise needs its fuzzy sets (memberships = [...])",
                ));
            }
            let (spec, sets) = split(p);
            check_premise(origin, &key, &spec, n, false)?;
            prove_cover(origin, &format!("{key}.memberships"), &sets, p.domain)?;
            if let Some(j) = self.premises[..k].iter().position(|q| q.state == p.state) {
                return Err(err(
                    origin,
                    &format!("{key}.state"),
                    format!(
                        "state {} is premise {} already: a grid's premises are distinct states",
                        p.state,
                        j + 1
                    ),
                ));
            }
            rules = rules.saturating_mul(p.memberships.len());
        }
        if rules > MAX_TS_RULES {
            return Err(err(
                origin,
                "premises",
                format!(
                    "the grid of the premises' sets has {rules} rules; a [ts] model has at most {MAX_TS_RULES}, and the certificate's vertices grow as the cube of the rules"
                ),
            ));
        }
        if self
            .premises
            .iter()
            .any(|p| p.measured != self.premises[0].measured)
        {
            return Err(err(
                origin,
                "premises",
                "measured must be the same for every premise: the observer and the controller read all of them from the sensors or estimate all of them",
            ));
        }
        if self.premises.len() == 1 {
            let (spec, sets) = split(&self.premises[0]);
            self.premise = spec;
            self.memberships = sets;
        } else {
            self.grid = self.premises.iter().map(split).collect();
            self.premise = self.grid[0].0.clone();
        }
        self.premises_derived = true;
        Ok(())
    }

    /// With `[ts.sector]`: the rule matrices, the memberships and the premise built from the
    /// quasi-LPV form by sector nonlinearity (METHOD.md §11), with its proven premise bounds,
    /// its exactness against `[ts.equations]` on samples of the region and its membership-rate
    /// bound recorded in [`TsSection::sector_summary`]; without the section, nothing.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts.sector]` and the reason: A, B, memberships or premise written
    /// beside it, no `[ts.equations]`, any error of the construction (an unknown symbol, a
    /// region without the equilibrium, an unbounded or constant premise, …), a mismatch above
    /// [`SECTOR_TOLERANCE`].
    pub fn derive_sector(&mut self, origin: &str) -> Result<(), Error> {
        let Some(sec) = self.sector.clone() else {
            return Ok(());
        };
        if self.sector_summary.is_some() {
            return Ok(());
        }
        let e = |key: &str, what: String| section_error(origin, "ts.sector", key, what);
        if !self.a.is_empty()
            || !self.b.is_empty()
            || !self.memberships.is_empty()
            || self.premise != PremiseSpec::default()
        {
            return Err(e(
                "",
                "give either A, B, memberships and premise in [ts], or [ts.sector], not both"
                    .into(),
            ));
        }
        let Some(eq) = &self.equations else {
            return Err(e(
                "",
                "needs [ts.equations]: the construction is checked against the plant's own equations"
                    .into(),
            ));
        };
        if !(sec.u_max.is_finite() && sec.u_max > 0.0) {
            return Err(e(
                "u_max",
                format!("must be finite and > 0, got {}", sec.u_max),
            ));
        }
        let nd = self.bd.first().map_or(0, Vec::len);
        // the disturbances are 0 in the check (B_d is constant and given in [ts])
        let constants: Vec<(String, f64)> = (eq.parameters.iter().map(|(k, v)| (k.clone(), *v)))
            .chain(
                self.disturbance_names(nd)
                    .into_iter()
                    .map(|d| (d.name, 0.0)),
            )
            .collect();
        let list = sec.premise_list().map_err(|why| e("premise", why))?;
        if list.len() >= usize::BITS as usize || 1usize << list.len() > MAX_TS_RULES {
            return Err(e(
                "premises",
                format!(
                    "{} premises would give 2^{} rules; a [ts] model has at most {MAX_TS_RULES} (6 premises), and the certificate's vertices grow as the cube of the rules (2 premises: 64, 3: 512, 4: 4096)",
                    list.len(),
                    list.len()
                ),
            ));
        }
        if list.iter().any(|p| p.measured != list[0].measured) {
            return Err(e(
                "premises",
                "measured must be the same for every premise: the observer and the controller read all of them from the sensors or estimate all of them".into(),
            ));
        }
        let premise_names: Vec<String> = list.iter().map(|p| p.name.clone()).collect();
        let lpv = tsmodel::sector::QuasiLpv {
            states: self.states.iter().map(|s| s.name.clone()).collect(),
            inputs: self.inputs.iter().map(|s| s.name.clone()).collect(),
            dynamics: eq.dx.clone(),
            premises: list
                .iter()
                .map(|p| (p.name.clone(), p.expr.clone()))
                .collect(),
            a: sec.a.clone(),
            b: sec.b.clone(),
            constants,
        };
        let region: Vec<(f64, f64)> = sec.region.iter().map(|r| (r[0], r[1])).collect();
        let model =
            tsmodel::sector::SectorModel::new(&lpv, &region).map_err(|er| e("", er.to_string()))?;
        let samples = 4000;
        let (rewrite, affine) = model
            .exactness(samples, sec.u_max, 1)
            .map_err(|er| e("", er.to_string()))?;
        if rewrite > SECTOR_TOLERANCE {
            return Err(e(
                "A",
                format!(
                    "A(z) x + B(z) u differs from [ts.equations] dx by {rewrite:.2e} (relative) on the region: the quasi-LPV form must equal the dynamics"
                ),
            ));
        }
        if affine > SECTOR_TOLERANCE {
            return Err(e(
                "A",
                format!(
                    "an entry of A(z) or B(z) is not affine in {}: the corner models miss it by {affine:.2e} (relative)",
                    premise_names.join(", ")
                ),
            ));
        }
        let m = self.inputs.len();
        let u_box = vec![
            tsmodel::interval::Interval {
                lo: -sec.u_max,
                hi: sec.u_max
            };
            m
        ];
        let rate = model
            .membership_rate_bound(&u_box)
            .map(|(phi, _)| phi)
            .map_err(|er| er.to_string());
        self.a = model.a.iter().map(matrix_rows).collect();
        self.b = model.b.iter().map(matrix_rows).collect();
        let names: Vec<&str> = self.states.iter().map(|s| s.name.as_str()).collect();
        let mut specs = Vec::new();
        for (k, p) in list.iter().enumerate() {
            let z = model.premise_bounds[k];
            let premise = tsmodel::interval::Expression::parse("premise", &p.expr, &names)
                .map_err(|er| e("premise.expr", er.to_string()))?;
            let first_state = (0..names.len()).find(|&j| premise.uses(j)).unwrap_or(0);
            let sets = vec![
                Membership::Sector {
                    lo: z.lo,
                    hi: z.hi,
                    upper: false,
                },
                Membership::Sector {
                    lo: z.lo,
                    hi: z.hi,
                    upper: true,
                },
            ];
            let spec = PremiseSpec {
                name: p.name.clone(),
                state: first_state + 1,
                expr: Some(p.expr.clone()),
                abs: false,
                measured: p.measured,
                domain: [z.lo, z.hi],
                memberships: Vec::new(),
            };
            specs.push((spec, sets));
        }
        let z = model.premise_bounds[0];
        self.premise = specs[0].0.clone();
        if specs.len() == 1 {
            self.memberships = specs[0].1.clone();
        } else {
            self.grid = specs;
        }
        self.sector_summary = Some(SectorSummary {
            premise_bounds: [z.lo, z.hi],
            premises: (premise_names.iter().zip(&model.premise_bounds))
                .map(|(n, b)| (n.clone(), [b.lo, b.hi]))
                .collect(),
            region: sec.region.clone(),
            rewrite_error: rewrite,
            affine_error: affine,
            assembled_error: f64::NAN,
            samples,
            membership_rate_bound: rate,
        });
        let assembled = self.assembled_error(origin, &sec.region, sec.u_max, samples)?;
        if assembled.is_nan() || assembled > SECTOR_TOLERANCE {
            return Err(e(
                "",
                format!(
                    "the T–S model as assembled (rule matrices, rule base, premise map) differs from [ts.equations] by {assembled:.2e} (relative) on the region, although the construction is exact: an internal error, please report it"
                ),
            ));
        }
        if let Some(summary) = &mut self.sector_summary {
            summary.assembled_error = assembled;
        }
        Ok(())
    }

    /// Worst relative mismatch `|f − f_TS| / (1 + |f|)` of the section's model (as
    /// `sim::run::TsPlant` evaluates it) against `[ts.equations]` on `samples` uniform samples
    /// of `region` plus its corners (up to 2^10, as the construction's own check), inputs uniform in `[−u_max, u_max]`, d = 0.
    fn assembled_error(
        &self,
        origin: &str,
        region: &[[f64; 2]],
        u_max: f64,
        samples: usize,
    ) -> Result<f64, Error> {
        use rand::{Rng, SeedableRng};
        use sim::run::Plant as _;
        let model = self.model(origin)?;
        let premise = self.premise_map(origin)?;
        let Some(eq) = self.equation_plant(origin)? else {
            return Ok(0.0);
        };
        let ts = sim::run::TsPlant {
            model: &model,
            premise: &premise,
        };
        let (n, m, nd) = (model.n(), model.m(), model.nd());
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        // the corners as `tsmodel::sector::SectorModel::exactness` takes them
        let corners = 1usize << n.min(10);
        let (mut x, mut u, d) = (vec![0.0; n], vec![0.0; m], vec![0.0; nd]);
        let (mut f, mut g) = (vec![0.0; n], vec![0.0; n]);
        let mut worst = 0.0f64;
        for k in 0..samples + corners {
            for (j, (xj, [lo, hi])) in x.iter_mut().zip(region).enumerate() {
                *xj = if k < samples {
                    rng.random_range(*lo..=*hi)
                } else if (k - samples) >> j & 1 == 1 {
                    *hi
                } else {
                    *lo
                };
            }
            for uk in &mut u {
                *uk = rng.random_range(-u_max..=u_max);
            }
            eq.derivative(&x, &u, &d, &mut f);
            ts.derivative(&x, &u, &d, &mut g);
            if f.iter().any(|v| !v.is_finite()) {
                // the equations themselves are undefined here: the construction's own check
                // (which passed) skips such a sample too; it says nothing of the translation
                continue;
            }
            for (fi, gi) in f.iter().zip(&g) {
                // a model not finite where the equations are (no rule fires) is the worst
                let e = (fi - gi).abs() / (1.0 + fi.abs());
                worst = if e.is_nan() {
                    f64::INFINITY
                } else {
                    worst.max(e)
                };
            }
        }
        Ok(worst)
    }

    /// Derives `A` and `B` of a `[ts.linearization]` case (METHOD.md §11b): the equations of
    /// `[ts.equations]` (disturbances 0) linearised at each operating point by
    /// `tsmodel::linearize` (the Jacobian at the equilibrium, Teixeira–Żak's least change of it
    /// through `f(x_k, 0)` elsewhere). No-op without the section or when already derived.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts.linearization]` and the reason: `A` or `B` written beside it,
    /// `[ts.sector]` beside it, no `[ts.equations]`, not one point per membership, a point whose
    /// premise is not at its membership's peak (its rule would fire elsewhere than where it was
    /// linearised) or outside the region, a region that does not contain the equilibrium,
    /// any error of the linearisation (a derivative that does not exist at a point, …).
    pub fn derive_linearization(&mut self, origin: &str) -> Result<(), Error> {
        let Some(lin) = self.linearization.clone() else {
            return Ok(());
        };
        if self.linearization_summary.is_some() {
            return Ok(());
        }
        let e = |key: &str, what: String| section_error(origin, "ts.linearization", key, what);
        if self.sector.is_some() {
            return Err(e(
                "",
                "give [ts.sector] or [ts.linearization], not both".into(),
            ));
        }
        if !self.a.is_empty() || !self.b.is_empty() {
            return Err(e(
                "",
                "A and B are derived here: remove them from [ts] (the memberships and the premise stay)".into(),
            ));
        }
        let Some(eq) = &self.equations else {
            return Err(e(
                "",
                "needs [ts.equations]: the rules are linearisations of the plant's own equations"
                    .into(),
            ));
        };
        let n = self.states.len();
        if lin.points.len() != self.memberships.len() {
            return Err(e(
                "points",
                format!(
                    "{} operating points for {} memberships: one point per rule",
                    lin.points.len(),
                    self.memberships.len()
                ),
            ));
        }
        if !lin.region.is_empty() {
            if lin.region.len() != n {
                return Err(e(
                    "region",
                    format!("{} intervals for {n} states", lin.region.len()),
                ));
            }
            for (s, [lo, hi]) in self.states.iter().zip(&lin.region) {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(e(
                        "region",
                        format!("'{}': need finite lo < hi, got [{lo}, {hi}]", s.name),
                    ));
                }
                if !(*lo <= 0.0 && 0.0 <= *hi) {
                    return Err(e(
                        "region",
                        format!(
                            "'{}': [{lo}, {hi}] does not contain the equilibrium 0",
                            s.name
                        ),
                    ));
                }
            }
        }
        // the disturbances enter as inputs of the linearisation, so that ∂f/∂d can be checked
        // against the B_d the case gives (the model's B_d is constant)
        let nd = self.bd.first().map_or(0, Vec::len);
        let m = self.inputs.len();
        let plant = tsmodel::linearize::EquationSet {
            states: self.states.iter().map(|s| s.name.clone()).collect(),
            inputs: (self.inputs.iter().map(|s| s.name.clone()))
                .chain(self.disturbance_names(nd).into_iter().map(|d| d.name))
                .collect(),
            dynamics: eq.dx.clone(),
            constants: eq.parameters.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        };
        let rule_base =
            RuleBase::new(self.memberships.clone()).map_err(|er| err(origin, "memberships", er))?;
        if self.premise.expr.is_none() && !(1..=n).contains(&self.premise.state) {
            return Err(err(
                origin,
                "premise.state",
                format!("must be 1 to {n} (1-based), got {}", self.premise.state),
            ));
        }
        let premise = self.premise_map(origin)?;
        for (k, (x, mu)) in lin.points.iter().zip(&self.memberships).enumerate() {
            if x.len() != n {
                return Err(e(
                    "points",
                    format!("point {} has {} values, expected {n}", k + 1, x.len()),
                ));
            }
            if let Some((s, [lo, hi])) = (self.states.iter().zip(&lin.region))
                .zip(x)
                .find(|((_, [lo, hi]), v)| !(lo..=hi).contains(v))
                .map(|((s, r), _)| (s, r))
            {
                return Err(e(
                    "points",
                    format!(
                        "point {} is outside the region in '{}' ([{lo}, {hi}])",
                        k + 1,
                        s.name
                    ),
                ));
            }
            use tsmodel::PremiseMap as _;
            let xi = premise.premise(x, &[]);
            // the rule must fire alone there (weight 1), so the model at x_k is A_k x_k
            let alone = rule_base.weights(xi).is_ok_and(|w| w[k] >= 1.0 - 1e-9);
            if !alone {
                return Err(e(
                    "points",
                    format!(
                        "point {} has premise {} = {xi}, where rule {} does not fire alone (its membership peaks at {}): a rule must be linearised where it fires",
                        k + 1,
                        self.premise.name,
                        k + 1,
                        mu.peak()
                    ),
                ));
            }
        }
        let rules = tsmodel::linearize::linearize(&plant, &lin.points)
            .map_err(|er| e("", er.to_string()))?;
        for (k, full) in rules.b.iter().enumerate() {
            for (i, row) in self.bd.iter().enumerate() {
                for (c, &given) in row.iter().enumerate() {
                    let derived = full[(i, m + c)];
                    if (derived - given).abs() > 1e-9 * (1.0 + given.abs()) {
                        return Err(e(
                            "",
                            format!(
                                "Bd[{}][{}] = {given} in [ts], but the equations give ∂dx[{}]/∂{} = {derived} at operating point {}: the disturbance enters as B_d d",
                                i + 1,
                                c + 1,
                                i + 1,
                                self.disturbance_names(nd)[c].name,
                                k + 1
                            ),
                        ));
                    }
                }
            }
        }
        self.a = rules.a.iter().map(matrix_rows).collect();
        self.b = rules
            .b
            .iter()
            .map(|full| matrix_rows(&full.columns(0, m).into_owned()))
            .collect();
        self.linearization_summary = Some(LinearizationSummary {
            points: lin.points.clone(),
            region: lin.region.clone(),
            dropped_offsets: rules.dropped_offsets,
        });
        Ok(())
    }

    /// The states the premise uses (0-based): those of `premise.expr` (and of premises 2 … p
    /// of a grid), or `premise.state`.
    ///
    /// # Errors
    /// As [`TsSection::premise_map`].
    pub fn premise_states(&self, origin: &str) -> Result<Vec<usize>, Error> {
        let map = self.premise_map(origin)?;
        let first = |j: usize| match &map.expr {
            Some(expr) => expr.uses(j),
            None => j == map.index,
        };
        Ok((0..self.states.len())
            .filter(|&j| first(j) || map.more.iter().any(|e| e.uses(j)))
            .collect())
    }

    /// With `premise.measured`: every state the premise uses must be a combination of the
    /// fault-free sensors, the rows of `U C` with `U D_f = 0` (METHOD.md §6a); checked when the
    /// case is read, so the message names the file.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts] premise.measured` and the state that is not measured.
    pub fn check_measured(&self, origin: &str, model: &TsModel) -> Result<(), Error> {
        if !self.premise.measured {
            return Ok(());
        }
        let plant =
            synth::descriptor::Plant::from_ts(model, &[]).map_err(|e| err(origin, "model", e))?;
        let uc = synth::structure::analyse(&plant).fault_free_combinations * &plant.c;
        let rank = |m: &DMatrix<f64>| tsmodel::linalg::rank(m, 1e-9);
        for j in self.premise_states(origin)? {
            let mut stacked = uc.clone().insert_row(uc.nrows(), 0.0);
            stacked[(uc.nrows(), j)] = 1.0;
            if uc.nrows() == 0 || rank(&stacked) > rank(&uc) {
                // a grid written by hand names the entry whose state it is
                let key = match self
                    .grid
                    .iter()
                    .position(|(p, _)| p.expr.is_none() && p.state == j + 1)
                {
                    Some(k) if self.sector.is_none() => format!("premises[{}].measured", k + 1),
                    _ => "premise.measured".to_string(),
                };
                return Err(err(
                    origin,
                    &key,
                    format!(
                        "the premise uses '{}', which is not a combination of the fault-free sensors (the rows of U C, U D_f = 0): it can only be estimated; remove `measured`",
                        self.states[j].name
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Names of the disturbances (given, or `d1`, `d2`, …).
    pub fn disturbance_names(&self, nd: usize) -> Vec<Named> {
        default_names(&self.disturbances, nd, "d")
    }

    /// Names of the sensors (given, or `y1`, `y2`, …).
    pub fn sensor_names(&self, p: usize) -> Vec<Named> {
        default_names(&self.sensors, p, "y")
    }

    /// Checks the campaign section.
    ///
    /// # Errors
    /// [`Error::Input`] naming the key.
    pub fn validate_campaign(&self, origin: &str) -> Result<(), Error> {
        let Some(c) = &self.campaign else {
            return Ok(());
        };
        if c.runs == 0 || c.runs > 1_000_000 {
            return Err(err(
                origin,
                "campaign.runs",
                format!("1 to 10⁶, got {}", c.runs),
            ));
        }
        if !(c.perturbation.is_finite() && (0.0..1.0).contains(&c.perturbation)) {
            return Err(err(
                origin,
                "campaign.perturbation",
                format!("a relative size in [0, 1), got {}", c.perturbation),
            ));
        }
        let [lo, hi] = c.x0_scale;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi) {
            return Err(err(
                origin,
                "campaign.x0_scale",
                format!("needs 0 ≤ lo ≤ hi, got [{lo}, {hi}]"),
            ));
        }
        if !(c.settle.is_finite() && c.settle > 0.0) {
            return Err(err(
                origin,
                "campaign.settle",
                format!("must be positive, got {}", c.settle),
            ));
        }
        Ok(())
    }
}

fn default_names(given: &[Named], len: usize, prefix: &str) -> Vec<Named> {
    if given.len() == len {
        given.to_vec()
    } else {
        (1..=len)
            .map(|k| Named {
                name: format!("{prefix}{k}"),
                unit: String::new(),
            })
            .collect()
    }
}

/// Sections that describe the vehicle and therefore cannot appear beside `[ts]`.
pub const VEHICLE_SECTIONS: [&str; 7] = [
    "vehicle",
    "tyre",
    "fit",
    "model",
    "performance",
    "campaign",
    "bank",
];
