//! `tsftc sweep`: a model template swept over a parameter grid — the feasibility-region maps by
//! which conditions are compared in the literature (e.g. Fang, Kwok & Shi, IEEE TFS 14(3), 2006,
//! Fig. 2, on the Kim & Lee benchmark).
//!
//! The template is a MODEL.json ([`crate::matrices::model_file`]) in which any number may instead be a
//! string: an expression of the parameters in the language of the scenario formulas
//! (`sim::signal`: exmex, the same functions, constants and infix operators, no exponent
//! notation), with the parameters in place of `t`. Every grid point is instantiated and checked
//! as a model file before any solve, then every (point, condition) pair is solved in parallel
//! (rayon). A point counts as verified only if the answer passes the f64 re-check of its LMIs
//! and the independent check on the closed loop (`synth::controller::closed_loop_check` for the
//! quadratic conditions, `synth::fuzzy_lyapunov::derivative_check` for the fuzzy Lyapunov one),
//! both run again here on the returned matrices.

use crate::matrices::model_file::ModelFile;
use crate::Error;
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::Value;
use synth::controller::{
    closed_loop_check, design_controller, ControllerOptions, Relaxation, SIMPLEX_GRID,
};
use synth::fuzzy_lyapunov::{derivative_check, design_pdc, FuzzyLyapunovOptions};
use synth::SynthError;

/// The largest grid accepted (every row stays in memory for the CSV and the map).
pub const MAX_POINTS: usize = 1_000_000;

/// One swept parameter: `NAME=START:STEP:STOP`, values `START + i·STEP` up to `STOP`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParamRange {
    /// The name used in expressions.
    pub name: String,
    /// First value.
    pub start: f64,
    /// Increment (non-zero; its sign goes from START towards STOP).
    pub step: f64,
    /// Last value (included when it lies on the grid, to 1e-9 of a step).
    pub stop: f64,
    /// Number of values.
    pub count: usize,
}

impl ParamRange {
    /// The `i`-th value (by multiplication, so no rounding drift accumulates).
    pub fn value(&self, i: usize) -> f64 {
        let v = self.start + i as f64 * self.step;
        // 2 + 0.5·i should print as such: snap to the nearest multiple of 1e-12
        (v * 1e12).round() / 1e12
    }
}

/// Names a parameter may not take: they mean something in an expression already.
fn reserved(name: &str) -> bool {
    sim::signal::FORMULA_FUNCTIONS.contains(&name)
        || sim::signal::FORMULA_CONSTANTS.contains(&name)
        || sim::signal::FORMULA_INFIX.contains(&name)
}

/// Parses `--param NAME=START:STEP:STOP`.
///
/// # Errors
/// [`Error::Input`] naming the argument: syntax, a non-identifier or reserved name, non-finite
/// numbers, a zero step, a step pointing away from STOP (an empty range).
pub fn parse_param(arg: &str) -> Result<ParamRange, Error> {
    let bad = |why: String| Error::Input(format!("--param '{arg}': {why}"));
    let (name, range) = arg
        .split_once('=')
        .ok_or_else(|| bad("expected NAME=START:STEP:STOP, e.g. a=2:0.5:9".into()))?;
    let name = name.trim();
    let ident = name
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !ident {
        return Err(bad(format!(
            "'{name}' is not a name (letters, digits and _, starting with a letter)"
        )));
    }
    if reserved(name) {
        return Err(bad(format!(
            "'{name}' is a function, constant or operator of the expression language"
        )));
    }
    let parts: Vec<&str> = range.split(':').collect();
    if parts.len() != 3 {
        return Err(bad(format!(
            "expected START:STEP:STOP (three numbers separated by ':'), got {} part(s)",
            parts.len()
        )));
    }
    let num = |s: &str, what: &str| -> Result<f64, Error> {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| bad(format!("{what} '{s}' is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(bad(format!("{what} '{s}' is not finite")))
        }
    };
    let (start, step, stop) = (
        num(parts[0], "START")?,
        num(parts[1], "STEP")?,
        num(parts[2], "STOP")?,
    );
    if step == 0.0 {
        return Err(bad("STEP must not be 0".into()));
    }
    let spans = (stop - start) / step;
    if spans < -1e-9 {
        return Err(bad(format!(
            "empty range: STEP {step} leads away from STOP {stop}"
        )));
    }
    if spans > MAX_POINTS as f64 {
        return Err(bad(format!(
            "more than {MAX_POINTS} values (at most {MAX_POINTS} grid points are allowed)"
        )));
    }
    let count = (spans + 1e-9).floor() as usize + 1;
    Ok(ParamRange {
        name: name.to_string(),
        start,
        step,
        stop,
        count,
    })
}

/// The number of grid points of `params`, checked against [`MAX_POINTS`].
///
/// # Errors
/// [`Error::Input`] without parameters, for a repeated name, or above [`MAX_POINTS`].
pub fn grid_size(params: &[ParamRange]) -> Result<usize, Error> {
    if params.is_empty() {
        return Err(Error::Input(
            "empty grid: give at least one --param NAME=START:STEP:STOP".into(),
        ));
    }
    for (i, p) in params.iter().enumerate() {
        if params[..i].iter().any(|q| q.name == p.name) {
            return Err(Error::Input(format!("--param '{}' is given twice", p.name)));
        }
    }
    let mut total: usize = 1;
    for p in params {
        total = total.checked_mul(p.count).filter(|t| *t <= MAX_POINTS).ok_or_else(|| {
            let counts: Vec<String> = params
                .iter()
                .map(|q| format!("{} {}", q.name, q.count))
                .collect();
            Error::Input(format!(
                "the grid has more than {MAX_POINTS} points ({}); use coarser steps or several sweeps",
                counts.join(" × ")
            ))
        })?;
    }
    if total == 0 {
        return Err(Error::Input("empty grid".into()));
    }
    Ok(total)
}

/// What a sweep solves at each point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Condition {
    /// PDC synthesis with a common quadratic Lyapunov function (`synth::controller`), the double
    /// sum replaced by the relaxation.
    Quadratic(Relaxation),
    /// State-feedback PDC with a fuzzy Lyapunov function under `|ḣ_k| ≤ phi` for every rule
    /// (`synth::fuzzy_lyapunov::design_pdc`), the double sum replaced by the relaxation.
    FuzzyLyapunov {
        /// The bound on every `|ḣ_k|` (1/s).
        phi: f64,
        /// The relaxation of the double sum.
        relaxation: Relaxation,
    },
}

/// The relaxation of the double sum in a fuzzy-Lyapunov condition when none is named.
pub const FUZZY_DEFAULT_RELAXATION: Relaxation = Relaxation::Polya(2);

impl Condition {
    /// `all-pairs`, `polya:4`, `fuzzy-lyapunov:PHI:RELAXATION`.
    pub fn name(&self) -> String {
        match self {
            Condition::Quadratic(r) => r.name(),
            Condition::FuzzyLyapunov { phi, relaxation } => {
                format!("fuzzy-lyapunov:{phi}:{relaxation}")
            }
        }
    }

    /// Which class of Lyapunov function the condition certifies, and under what premise.
    pub fn class(&self) -> String {
        match self {
            Condition::Quadratic(_) => "quadratic (common P, any memberships)".into(),
            Condition::FuzzyLyapunov { phi, .. } => format!(
                "non-quadratic (fuzzy Lyapunov Σ h_k P_k), only for memberships with |dh_k/dt| ≤ {phi} 1/s"
            ),
        }
    }

    /// One sentence on why the condition is valid (see [`Relaxation::validity`]).
    pub fn validity(&self) -> String {
        match self {
            Condition::Quadratic(r) => r.validity(),
            Condition::FuzzyLyapunov { phi, relaxation } => format!(
                "fuzzy-lyapunov (Tanaka, Hori, Wang 2003; Mozelli, Palhares, Avellar 2009): \
                 V̇ ≤ xᵀ(Σ φ_k (P_k + Y) + He(P(h) A_cl(h)))x < 0 holds only while every \
                 |dh_k/dt| ≤ φ_k = {phi}, and its double sum is relaxed by {}",
                relaxation.validity()
            ),
        }
    }
}

/// Parses one condition of `--relaxation`: a relaxation name (quadratic: `all-pairs`, `tuan`,
/// `kim-lee`, `liu-zhang`, `polya:D`, `subdivision:L`), or
/// `fuzzy-lyapunov:PHI` / `fuzzy-lyapunov:PHI:RELAXATION`.
///
/// # Errors
/// [`Error::Input`] naming the entry; a fuzzy Lyapunov condition without a bound is refused.
pub fn parse_condition(s: &str) -> Result<Condition, Error> {
    let s = s.trim();
    if let Some(rest) = s
        .strip_prefix("fuzzy-lyapunov")
        .filter(|r| r.is_empty() || r.starts_with(':'))
    {
        let rest = rest.strip_prefix(':').unwrap_or("");
        let (phi, rel) = match rest.split_once(':') {
            Some((p, r)) => (p, Some(r)),
            None => (rest, None),
        };
        if phi.trim().is_empty() {
            return Err(Error::Input(format!(
                "--relaxation '{s}': a fuzzy Lyapunov function needs the bound |dh_k/dt| ≤ PHI \
                 (METHOD.md §5): write fuzzy-lyapunov:PHI or fuzzy-lyapunov:PHI:RELAXATION"
            )));
        }
        let phi: f64 = phi.trim().parse().map_err(|_| {
            Error::Input(format!("--relaxation '{s}': PHI '{phi}' is not a number"))
        })?;
        if !(phi.is_finite() && phi >= 0.0) {
            return Err(Error::Input(format!(
                "--relaxation '{s}': PHI must be finite and ≥ 0"
            )));
        }
        let relaxation = match rel {
            None => FUZZY_DEFAULT_RELAXATION,
            Some(r) => r
                .parse()
                .map_err(|why: String| Error::Input(format!("--relaxation '{s}': {why}")))?,
        };
        return Ok(Condition::FuzzyLyapunov { phi, relaxation });
    }
    s.parse().map(Condition::Quadratic).map_err(|why: String| {
        Error::Input(format!(
            "--relaxation '{s}': {why}, or fuzzy-lyapunov:PHI[:RELAXATION]"
        ))
    })
}

/// A number of the template: a constant or an expression of the parameters.
#[derive(Clone, Debug)]
enum Node {
    Const(Value),
    Expr {
        text: String,
        expr: Box<exmex::FlatEx<f64>>,
        /// For each variable of the expression (exmex's order), the parameter's index.
        args: Vec<usize>,
    },
    Array(Vec<Node>),
    Object(Vec<(String, Node)>),
}

/// Checks an expression's text like the scenario formulas (`sim::signal::check_formula`), with
/// the parameters as the variables.
fn check_expression(expr: &str, params: &[ParamRange]) -> Result<(), String> {
    let len = expr.chars().count();
    if len > sim::signal::MAX_FORMULA_CHARS {
        return Err(format!(
            "{len} characters, at most {} are allowed",
            sim::signal::MAX_FORMULA_CHARS
        ));
    }
    if expr.trim().is_empty() {
        return Err("empty expression".into());
    }
    let names: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
    let chars: Vec<char> = expr.chars().collect();
    let is_letter = |c: char| c.is_ascii_alphabetic() || c == '_';
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_ascii_digit() || c == '.' {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            let number: String = chars[start..i].iter().collect();
            if number.matches('.').count() > 1 || number == "." {
                return Err(format!(
                    "'{number}' at character {} is not a number",
                    start + 1
                ));
            }
            if chars.get(i).is_some_and(|n| is_letter(*n)) {
                return Err(format!(
                    "number '{number}' at character {} is followed directly by a letter (write \
                     the operator, e.g. 2*a; no exponent notation such as 1e-3)",
                    start + 1
                ));
            }
        } else if is_letter(c) || ('α'..='ω').contains(&c) || ('Α'..='Ω').contains(&c) {
            let start = i;
            while i < chars.len()
                && (is_letter(chars[i])
                    || chars[i].is_ascii_digit()
                    || ('α'..='ω').contains(&chars[i])
                    || ('Α'..='Ω').contains(&chars[i]))
            {
                i += 1;
            }
            let name: String = chars[start..i].iter().collect();
            if !(names.contains(&name.as_str()) || reserved(&name)) {
                return Err(format!(
                    "unknown parameter '{name}' at character {} (the parameters are {}; the \
                     functions {}; the constants {})",
                    start + 1,
                    names.join(", "),
                    sim::signal::FORMULA_FUNCTIONS.join(" "),
                    sim::signal::FORMULA_CONSTANTS.join(" ")
                ));
            }
        } else if c.is_whitespace() || "+-*/^()".contains(c) {
            i += 1;
        } else {
            return Err(format!(
                "character '{c}' at character {} is not allowed",
                i + 1
            ));
        }
    }
    Ok(())
}

fn compile_node(file: &str, field: &str, v: &Value, params: &[ParamRange]) -> Result<Node, Error> {
    Ok(match v {
        Value::String(text) => {
            use exmex::Express;
            let bad =
                |why: String| Error::Input(format!("{file}: {field}: expression '{text}': {why}"));
            check_expression(text, params).map_err(bad)?;
            let expr = exmex::parse::<f64>(text)
                .map_err(|e| bad(format!("cannot parse ({})", e.msg())))?;
            let mut args = Vec::new();
            for var in expr.var_names() {
                let idx = params
                    .iter()
                    .position(|p| p.name == *var)
                    .ok_or_else(|| bad(format!("unknown parameter '{var}'")))?;
                args.push(idx);
            }
            Node::Expr {
                text: text.clone(),
                expr: Box::new(expr),
                args,
            }
        }
        Value::Array(items) => Node::Array(
            items
                .iter()
                .enumerate()
                .map(|(i, x)| compile_node(file, &format!("{field}[{i}]"), x, params))
                .collect::<Result<_, _>>()?,
        ),
        Value::Object(map) => Node::Object(
            map.iter()
                .map(|(k, x)| {
                    let f = if field.is_empty() {
                        k.clone()
                    } else {
                        format!("{field}.{k}")
                    };
                    Ok((k.clone(), compile_node(file, &f, x, params)?))
                })
                .collect::<Result<_, Error>>()?,
        ),
        other => Node::Const(other.clone()),
    })
}

fn eval_node(node: &Node, values: &[f64], file: &str) -> Result<Value, Error> {
    Ok(match node {
        Node::Const(v) => v.clone(),
        Node::Expr { text, expr, args } => {
            use exmex::Express;
            let vars: Vec<f64> = args.iter().map(|&i| values[i]).collect();
            let x = expr
                .eval(&vars)
                .map_err(|e| Error::Input(format!("{file}: expression '{text}': {}", e.msg())))?;
            if !x.is_finite() {
                return Err(Error::Input(format!(
                    "{file}: expression '{text}' is not finite ({x})"
                )));
            }
            serde_json::json!(x)
        }
        Node::Array(items) => Value::Array(
            items
                .iter()
                .map(|n| eval_node(n, values, file))
                .collect::<Result<_, _>>()?,
        ),
        Node::Object(items) => Value::Object(
            items
                .iter()
                .map(|(k, n)| Ok((k.clone(), eval_node(n, values, file)?)))
                .collect::<Result<_, Error>>()?,
        ),
    })
}

/// A parsed model template.
#[derive(Clone, Debug)]
pub struct Template {
    file: String,
    root: Node,
    params: Vec<ParamRange>,
}

impl Template {
    /// Parses a template; every string must be an expression of `params`.
    ///
    /// # Errors
    /// [`Error::Input`] naming the file and the field: invalid JSON, an expression with an
    /// unknown parameter or a character the language does not have.
    pub fn parse(file: &str, text: &str, params: &[ParamRange]) -> Result<Self, Error> {
        let root: Value = serde_json::from_str(text)
            .map_err(|e| Error::Input(format!("{file}: invalid JSON: {e}")))?;
        if !root.is_object() {
            return Err(Error::Input(format!(
                "{file}: expected a JSON object at the top level"
            )));
        }
        Ok(Self {
            file: file.to_string(),
            root: compile_node(file, "", &root, params)?,
            params: params.to_vec(),
        })
    }

    /// The model at the parameter values `values` (in the order of the parameters), with
    /// every check a model file gets; errors name the file and the point.
    ///
    /// # Errors
    /// [`Error::Input`] for a non-finite expression or a model the reader refuses.
    pub fn instantiate(&self, values: &[f64]) -> Result<ModelFile, Error> {
        let at: Vec<String> = self
            .params
            .iter()
            .zip(values)
            .map(|(p, v)| format!("{} = {v}", p.name))
            .collect();
        let origin = format!("{} at {}", self.file, at.join(", "));
        let value = eval_node(&self.root, values, &origin)?;
        ModelFile::parse(&origin, &value.to_string())
    }
}

/// Sweep options.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepOptions {
    /// Decay rate α of the quadratic conditions (0: stabilisation, the benchmarks' question).
    pub decay: f64,
}

/// One (point, condition) result.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// The parameter values.
    pub values: Vec<f64>,
    /// The condition's name.
    pub condition: String,
    /// The conditions were found feasible (the solver answer passed our f64 re-check).
    pub feasible: bool,
    /// Feasible and the independent closed-loop check passed: the only points counted.
    pub verified: bool,
    /// Wall-clock seconds of the synthesis at this point.
    pub seconds: f64,
    /// Interior-point iterations of the deciding solve, when known.
    pub iterations: Option<u32>,
    /// `verified`, `infeasible`, `numerical-failure` or `unverified`.
    pub status: String,
    /// What decided it (empty for verified points).
    pub detail: String,
}

/// Counts of one condition over the grid.
#[derive(Clone, Debug, Serialize)]
pub struct ConditionCounts {
    /// The condition's name.
    pub condition: String,
    /// Which class of Lyapunov function it certifies.
    pub class: String,
    /// Why it is valid (one sentence).
    pub validity: String,
    /// Grid points.
    pub points: usize,
    /// Points that passed both soundness checks.
    pub verified: usize,
    /// Points the solver answered as infeasible.
    pub infeasible: usize,
    /// Points where the solver or a re-check failed (no answer either way).
    pub numerical_failure: usize,
    /// Points feasible by the LMIs that failed the independent check (counted as not verified).
    pub unverified: usize,
    /// Sum of the per-point synthesis times (s).
    pub solve_seconds: f64,
}

/// A finished sweep.
#[derive(Clone, Debug, Serialize)]
pub struct SweepResult {
    /// The template file.
    pub template: String,
    /// The grid.
    pub params: Vec<ParamRange>,
    /// The options.
    pub options: SweepOptions,
    /// Per-condition counts, in the order given.
    pub counts: Vec<ConditionCounts>,
    /// Wall-clock seconds of the whole sweep (instantiation and every solve).
    pub seconds: f64,
    /// Worker threads.
    pub threads: usize,
    /// Every (point, condition) row: points in grid order (the last parameter fastest), the
    /// conditions in the order given at each point.
    #[serde(skip)]
    pub rows: Vec<Row>,
}

/// The parameter values of grid point `index` (the last parameter varies fastest).
pub fn point(params: &[ParamRange], mut index: usize) -> Vec<f64> {
    let mut out = vec![0.0; params.len()];
    for (k, p) in params.iter().enumerate().rev() {
        out[k] = p.value(index % p.count);
        index /= p.count;
    }
    out
}

fn is_identity(c: &DMatrix<f64>) -> bool {
    c.is_square() && *c == DMatrix::identity(c.nrows(), c.ncols())
}

fn solve_point(
    model: &ModelFile,
    cond: Condition,
    opts: &SweepOptions,
) -> Result<(bool, bool, Option<u32>, String, String), Error> {
    let b = model
        .b
        .as_ref()
        .ok_or_else(|| Error::Input("the template has no B (the controller needs it)".into()))?;
    let n = model.n();
    let c = model.c.clone().unwrap_or_else(|| DMatrix::identity(n, n));
    let answer = |e: SynthError| -> Result<(bool, bool, Option<u32>, String, String), Error> {
        match e {
            SynthError::Infeasible { status, .. } => {
                Ok((false, false, None, "infeasible".into(), status))
            }
            SynthError::NumericalFailure { what, report, .. } => Ok((
                false,
                false,
                report.map(|r| r.iterations),
                "numerical-failure".into(),
                what,
            )),
            other => Err(Error::Synth(other)),
        }
    };
    // a feasible answer counts only if both the f64 re-check and the independent check pass
    let checked = |lmi_verified: bool,
                   check_passed: bool,
                   iterations: u32,
                   detail: String|
     -> Result<(bool, bool, Option<u32>, String, String), Error> {
        let verified = lmi_verified && check_passed;
        Ok((
            true,
            verified,
            Some(iterations),
            if verified { "verified" } else { "unverified" }.into(),
            if verified { String::new() } else { detail },
        ))
    };
    match cond {
        Condition::Quadratic(relaxation) => {
            let copts = ControllerOptions {
                relaxation,
                decay: opts.decay,
                ..Default::default()
            };
            match design_controller(&model.a, b, &c, &copts) {
                Ok(d) => {
                    // the sweep's own run of the independent check on the returned K and Q
                    let check =
                        closed_loop_check(&model.a, b, &c, &d.k, &d.q, d.alpha, SIMPLEX_GRID)?;
                    checked(
                        d.lmi.verified,
                        check.passed(),
                        d.lmi.iterations,
                        format!(
                            "LMI re-check {}, closed-loop check worst {:e} at h = {:?}",
                            d.lmi.verified, check.worst_lyapunov, check.worst_at
                        ),
                    )
                }
                Err(e) => answer(e),
            }
        }
        Condition::FuzzyLyapunov { phi, relaxation } => {
            if !is_identity(&c) {
                return Err(Error::Input(
                    "fuzzy-lyapunov is implemented for state feedback only: the template's C \
                     must be the identity or absent"
                        .into(),
                ));
            }
            if opts.decay != 0.0 {
                return Err(Error::Input(
                    "fuzzy-lyapunov certifies stabilisation only: use --decay 0".into(),
                ));
            }
            let fopts = FuzzyLyapunovOptions::new(vec![phi; model.a.len()], relaxation);
            match design_pdc(&model.a, b, &fopts) {
                Ok(d) => {
                    let check = derivative_check(&model.a, b, &d.k, &d.p, &d.phi, SIMPLEX_GRID);
                    checked(
                        d.lmi.verified,
                        check.passed(),
                        d.lmi.iterations,
                        format!(
                            "derivative check worst {:e} at h = {:?}, dh/dt = {:?}",
                            check.worst_derivative, check.worst_h, check.worst_rate
                        ),
                    )
                }
                Err(e) => answer(e),
            }
        }
    }
}

/// Runs the sweep: every grid point instantiated and checked first, then every (point,
/// condition) pair solved on rayon's pool.
///
/// # Errors
/// [`Error::Input`] for a bad grid, template or condition list (before any solve); synthesis
/// input errors.
pub fn run(
    template: &Template,
    conditions: &[Condition],
    opts: &SweepOptions,
) -> Result<SweepResult, Error> {
    let started = std::time::Instant::now();
    let total = grid_size(&template.params)?;
    if conditions.is_empty() {
        return Err(Error::Input(
            "--relaxation: give at least one condition".into(),
        ));
    }
    if !(opts.decay.is_finite() && opts.decay >= 0.0) {
        return Err(Error::Input(format!(
            "--decay {}: must be finite and ≥ 0",
            opts.decay
        )));
    }
    let points: Vec<Vec<f64>> = (0..total).map(|i| point(&template.params, i)).collect();
    let models: Vec<ModelFile> = points
        .par_iter()
        .map(|v| template.instantiate(v))
        .collect::<Result<_, _>>()?;
    let tasks: Vec<(usize, usize)> = (0..total)
        .flat_map(|p| (0..conditions.len()).map(move |c| (p, c)))
        .collect();
    let rows: Vec<Row> = tasks
        .par_iter()
        .map(|&(p, c)| {
            let t0 = std::time::Instant::now();
            let (feasible, verified, iterations, status, detail) =
                solve_point(&models[p], conditions[c], opts)?;
            Ok(Row {
                values: points[p].clone(),
                condition: conditions[c].name(),
                feasible,
                verified,
                seconds: t0.elapsed().as_secs_f64(),
                iterations,
                status,
                detail,
            })
        })
        .collect::<Result<_, Error>>()?;
    let counts = conditions
        .iter()
        .enumerate()
        .map(|(ci, cond)| {
            let mine = || rows.iter().skip(ci).step_by(conditions.len());
            let count = |s: &str| mine().filter(|r| r.status == s).count();
            ConditionCounts {
                condition: cond.name(),
                class: cond.class(),
                validity: cond.validity(),
                points: total,
                verified: mine().filter(|r| r.verified).count(),
                infeasible: count("infeasible"),
                numerical_failure: count("numerical-failure"),
                unverified: count("unverified"),
                solve_seconds: mine().map(|r| r.seconds).sum(),
            }
        })
        .collect();
    Ok(SweepResult {
        template: template.file.clone(),
        params: template.params.clone(),
        options: opts.clone(),
        counts,
        seconds: started.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
        rows,
    })
}

mod results;
pub use results::{counts_json, csv, figure, summary};

#[cfg(test)]
mod tests;
