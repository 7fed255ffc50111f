//! Signal vocabulary for scenarios (driver steer, disturbance, sensor faults). A closed set, so an
//! enum; formulas are parsed once (exmex) and evaluated fast.

use crate::SimError;
use serde::{Deserialize, Serialize};

/// One end of an interval.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// The end point belongs to the interval.
    Closed,
    /// It does not.
    Open,
}

/// One piece of a piecewise signal: `signal` on the interval from `from` to `to`.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Piece {
    /// Start time (s).
    pub from: f64,
    /// End time (s).
    pub to: f64,
    /// Is `from` included (default closed).
    #[serde(default = "closed")]
    pub from_end: End,
    /// Is `to` included (default open).
    #[serde(default = "open")]
    pub to_end: End,
    /// The value on the interval.
    pub signal: Box<Signal>,
}

fn closed() -> End {
    End::Closed
}
fn open() -> End {
    End::Open
}

/// A scalar signal of time.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Signal {
    /// A constant.
    Constant {
        /// The value.
        value: f64,
    },
    /// `before` until `at`, `after` from `at` on.
    Step {
        /// The switch time (s).
        at: f64,
        /// The value before `at`.
        before: f64,
        /// The value from `at` on.
        after: f64,
    },
    /// `slope · (t − from)` for t ≥ from, else 0.
    Ramp {
        /// Start time (s).
        from: f64,
        /// Slope (per s).
        slope: f64,
    },
    /// `amplitude · sin(2π f (t − on))` on [on, off], faded in and out by raised-cosine ramps of
    /// `ramp` seconds at both ends.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Frequency (Hz).
        frequency_hz: f64,
        /// Switch-on time (s).
        on: f64,
        /// Switch-off time (s).
        off: f64,
        /// Raised-cosine ramp length (s).
        ramp: f64,
    },
    /// `level` on [start + ramp, end − ramp] with linear ramps from 0 at `start` and to 0 at `end`.
    Trapezoid {
        /// Level.
        level: f64,
        /// Start time (s).
        start: f64,
        /// End time (s).
        end: f64,
        /// Linear ramp length (s).
        ramp: f64,
    },
    /// Pieces; zero outside every piece (the first piece containing t wins).
    Piecewise {
        /// The pieces, in time order.
        pieces: Vec<Piece>,
    },
    /// A formula in t, e.g. `0.3*sin(t+2)*exp(t/5)`: see [`check_formula`] for what is
    /// allowed (at most [`MAX_FORMULA_CHARS`] characters; numbers without exponents).
    Formula {
        /// The expression in t.
        expr: String,
    },
    /// Seeded white noise `std · N(0, 1)`, held constant over intervals of `hold` seconds (set
    /// `hold` to the RK4 step); the value is a pure function of (seed, ⌊t/hold⌋), so runs are
    /// reproducible and independent of the integrator's evaluation order.
    Noise {
        /// Standard deviation.
        std: f64,
        /// Seed.
        seed: u64,
        /// Hold time (s).
        hold: f64,
    },
    /// Sum of signals.
    Sum {
        /// The summands.
        terms: Vec<Signal>,
    },
}

/// A signal ready to evaluate: formulas parsed once.
#[derive(Clone, Debug)]
pub enum Compiled {
    /// See [`Signal::Constant`].
    Constant(f64),
    /// See [`Signal::Step`].
    Step {
        /// The switch time (s).
        at: f64,
        /// The value before `at`.
        before: f64,
        /// The value from `at` on.
        after: f64,
    },
    /// See [`Signal::Ramp`].
    Ramp {
        /// Start time (s).
        from: f64,
        /// Slope (per s).
        slope: f64,
    },
    /// See [`Signal::Sine`].
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Angular frequency (rad/s).
        omega: f64,
        /// Switch-on time (s).
        on: f64,
        /// Switch-off time (s).
        off: f64,
        /// Raised-cosine ramp length (s).
        ramp: f64,
    },
    /// See [`Signal::Trapezoid`].
    Trapezoid {
        /// Level.
        level: f64,
        /// Start time (s).
        start: f64,
        /// End time (s).
        end: f64,
        /// Raised-cosine ramp length (s).
        ramp: f64,
    },
    /// See [`Signal::Piecewise`].
    Piecewise(Vec<(f64, f64, End, End, Compiled)>),
    /// See [`Signal::Formula`]; `uses_t`: the formula has the variable t.
    Formula {
        /// The expression in t.
        expr: Box<exmex::FlatEx<f64>>,
        /// Whether the expression depends on t.
        uses_t: bool,
    },
    /// See [`Signal::Noise`].
    Noise {
        /// Standard deviation.
        std: f64,
        /// Seed.
        seed: u64,
        /// Hold time (s).
        hold: f64,
    },
    /// See [`Signal::Sum`].
    Sum(Vec<Compiled>),
}

/// The longest formula accepted, in characters: a formula a person writes is a line; parsing
/// time grows faster than linearly with the length, and every evaluation is linear in it.
pub const MAX_FORMULA_CHARS: usize = 2000;

/// Functions a formula may call, e.g. `sin(t)` (exmex's defaults; `log` is `ln`).
pub const FORMULA_FUNCTIONS: [&str; 26] = [
    "abs", "signum", "sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "asinh",
    "acosh", "atanh", "floor", "round", "ceil", "trunc", "fract", "exp", "sqrt", "cbrt", "ln",
    "log2", "log10", "log",
];

/// Named constants a formula may use.
pub const FORMULA_CONSTANTS: [&str; 6] = ["PI", "π", "E", "e", "TAU", "τ"];

/// Binary operators written as words between their operands, e.g. `t min 1`, `y atan2 x`.
pub const FORMULA_INFIX: [&str; 3] = ["atan2", "min", "max"];

fn allowed() -> String {
    format!(
        "allowed: the variable t; numbers like 0.25 (no exponent: write 0.001 or 10^(-3)); + - * / ^ and parentheses; the functions {}; the constants {}; the infix operators {} (as in 't min 1')",
        FORMULA_FUNCTIONS.join(" "),
        FORMULA_CONSTANTS.join(" "),
        FORMULA_INFIX.join(" ")
    )
}

/// The start of a formula for messages (a formula may be long).
fn shown(expr: &str) -> String {
    const SHOWN: usize = 60;
    if expr.chars().count() <= SHOWN {
        expr.to_string()
    } else {
        format!("{}…", expr.chars().take(SHOWN).collect::<String>())
    }
}

/// Checks a formula's text before it is parsed: at most [`MAX_FORMULA_CHARS`] characters;
/// only the variable `t`, numbers made of digits and one dot, the operators `+ - * / ^`,
/// parentheses, whitespace, the [`FORMULA_FUNCTIONS`], the [`FORMULA_CONSTANTS`] and the
/// [`FORMULA_INFIX`] operators. `Err` names the first offending character or name and its
/// position (1-based, in characters) and says what is allowed.
pub fn check_formula(expr: &str) -> Result<(), String> {
    let len = expr.chars().count();
    if len > MAX_FORMULA_CHARS {
        return Err(format!(
            "{len} characters, at most {MAX_FORMULA_CHARS} are allowed"
        ));
    }
    if expr.trim().is_empty() {
        return Err(format!("empty formula; {}", allowed()));
    }
    let chars: Vec<char> = expr.chars().collect();
    let is_letter = |c: char| {
        c.is_ascii_alphabetic() || c == '_' || ('α'..='ω').contains(&c) || ('Α'..='Ω').contains(&c)
    };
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
                    "'{number}' at character {} is not a number; {}",
                    start + 1,
                    allowed()
                ));
            }
            if let Some(&next) = chars.get(i) {
                if is_letter(next) || next.is_ascii_digit() {
                    return Err(format!(
                        "number '{number}' at character {} is followed directly by '{next}' (write the operator, e.g. 2*t; no exponent notation such as 1e-3); {}",
                        start + 1,
                        allowed()
                    ));
                }
            }
        } else if is_letter(c) {
            let start = i;
            while i < chars.len() && (is_letter(chars[i]) || chars[i].is_ascii_digit()) {
                i += 1;
            }
            let name: String = chars[start..i].iter().collect();
            let known = name == "t"
                || FORMULA_FUNCTIONS.contains(&name.as_str())
                || FORMULA_CONSTANTS.contains(&name.as_str())
                || FORMULA_INFIX.contains(&name.as_str());
            if !known {
                return Err(format!(
                    "unknown name '{name}' at character {}; {}",
                    start + 1,
                    allowed()
                ));
            }
        } else if c.is_whitespace() || "+-*/^()".contains(c) {
            i += 1;
        } else {
            return Err(format!(
                "character '{c}' at character {} is not allowed; {}",
                i + 1,
                allowed()
            ));
        }
    }
    Ok(())
}

fn finite(what: &str, vals: &[f64]) -> Result<(), SimError> {
    if vals.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(SimError::Signal(format!("{what}: non-finite parameter")))
    }
}

impl Signal {
    /// Validates and parses.
    pub fn compile(&self) -> Result<Compiled, SimError> {
        Ok(match self {
            Signal::Constant { value } => {
                finite("constant", &[*value])?;
                Compiled::Constant(*value)
            }
            Signal::Step { at, before, after } => {
                finite("step", &[*at, *before, *after])?;
                Compiled::Step {
                    at: *at,
                    before: *before,
                    after: *after,
                }
            }
            Signal::Ramp { from, slope } => {
                finite("ramp", &[*from, *slope])?;
                Compiled::Ramp {
                    from: *from,
                    slope: *slope,
                }
            }
            Signal::Sine {
                amplitude,
                frequency_hz,
                on,
                off,
                ramp,
            } => {
                finite("sine", &[*amplitude, *frequency_hz, *on, *off, *ramp])?;
                if off < on || *ramp < 0.0 || 2.0 * ramp > off - on {
                    return Err(SimError::Signal(format!("sine: needs on ≤ off and 0 ≤ 2·ramp ≤ off − on (on {on}, off {off}, ramp {ramp})")));
                }
                Compiled::Sine {
                    amplitude: *amplitude,
                    omega: 2.0 * std::f64::consts::PI * frequency_hz,
                    on: *on,
                    off: *off,
                    ramp: *ramp,
                }
            }
            Signal::Trapezoid {
                level,
                start,
                end,
                ramp,
            } => {
                finite("trapezoid", &[*level, *start, *end, *ramp])?;
                if end < start || *ramp < 0.0 || 2.0 * ramp > end - start {
                    return Err(SimError::Signal(format!("trapezoid: needs start ≤ end and 0 ≤ 2·ramp ≤ end − start (start {start}, end {end}, ramp {ramp})")));
                }
                Compiled::Trapezoid {
                    level: *level,
                    start: *start,
                    end: *end,
                    ramp: *ramp,
                }
            }
            Signal::Piecewise { pieces } => {
                let mut out = Vec::with_capacity(pieces.len());
                for (i, p) in pieces.iter().enumerate() {
                    finite(&format!("piece {i}"), &[p.from, p.to])?;
                    if p.to < p.from {
                        return Err(SimError::Signal(format!(
                            "piece {i}: from {} is after to {}",
                            p.from, p.to
                        )));
                    }
                    out.push((p.from, p.to, p.from_end, p.to_end, p.signal.compile()?));
                }
                Compiled::Piecewise(out)
            }
            Signal::Formula { expr } => {
                use exmex::Express;
                check_formula(expr)
                    .map_err(|e| SimError::Signal(format!("formula '{}': {e}", shown(expr))))?;
                let parsed = exmex::parse::<f64>(expr).map_err(|e| {
                    SimError::Signal(format!(
                        "formula '{}': cannot parse ({}); {}",
                        shown(expr),
                        e.msg(),
                        allowed()
                    ))
                })?;
                let names = parsed.var_names().to_vec();
                if names.iter().any(|n| n != "t") {
                    return Err(SimError::Signal(format!(
                        "formula '{}': only the variable t is allowed, found {names:?}",
                        shown(expr)
                    )));
                }
                Compiled::Formula {
                    uses_t: !names.is_empty(),
                    expr: Box::new(parsed),
                }
            }
            Signal::Noise { std, seed, hold } => {
                finite("noise", &[*std, *hold])?;
                if *std < 0.0 || *hold <= 0.0 {
                    return Err(SimError::Signal(format!(
                        "noise: needs std ≥ 0 and hold > 0 (std {std}, hold {hold})"
                    )));
                }
                Compiled::Noise {
                    std: *std,
                    seed: *seed,
                    hold: *hold,
                }
            }
            Signal::Sum { terms } => Compiled::Sum(
                terms
                    .iter()
                    .map(Signal::compile)
                    .collect::<Result<_, _>>()?,
            ),
        })
    }
}

/// Standard normal sample k of stream `seed` (Box–Muller on two SplitMix64 uniforms), so
/// sample k of a stream needs no state.
fn gaussian(seed: u64, k: i64) -> f64 {
    use crate::random::{box_muller, splitmix64};
    let base = splitmix64(seed ^ splitmix64(k as u64));
    let u1 = ((splitmix64(base) >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = ((splitmix64(base ^ 0xD1B5_4A32_D192_ED03) >> 11) as f64) / (1u64 << 53) as f64;
    box_muller(u1, u2)
}

fn raised_cosine(x: f64) -> f64 {
    0.5 - 0.5 * (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos()
}

impl Compiled {
    /// Value at `t`, with interval membership decided at `probe` (normally `probe = t`; an
    /// integrator passes a time strictly inside its current step segment, so a step that ends
    /// on a switch time sees the value from inside the segment — the left or right limit).
    #[inline]
    pub fn value_probe(&self, t: f64, probe: f64) -> f64 {
        match self {
            Compiled::Constant(v) => *v,
            Compiled::Step { at, before, after } => {
                if probe >= *at {
                    *after
                } else {
                    *before
                }
            }
            Compiled::Ramp { from, slope } => {
                if probe >= *from {
                    slope * (t - from)
                } else {
                    0.0
                }
            }
            Compiled::Sine {
                amplitude,
                omega,
                on,
                off,
                ramp,
            } => {
                if probe < *on || probe > *off {
                    return 0.0;
                }
                // Only the ramp t is in needs its cosine: min of the two ramps, without computing
                // the one that is 1.
                let env = if *ramp > 0.0 && t < on + ramp {
                    raised_cosine((t - on) / ramp)
                } else if *ramp > 0.0 && t > off - ramp {
                    raised_cosine((off - t) / ramp)
                } else {
                    1.0
                };
                amplitude * env * (omega * (t - on)).sin()
            }
            Compiled::Trapezoid {
                level,
                start,
                end,
                ramp,
            } => {
                if probe < *start || probe > *end {
                    return 0.0;
                }
                let env = if *ramp > 0.0 {
                    ((t - start) / ramp).min((end - t) / ramp).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                level * env
            }
            Compiled::Piecewise(pieces) => {
                for (from, to, fe, te, s) in pieces {
                    let after_from = probe > *from || (probe == *from && *fe == End::Closed);
                    let before_to = probe < *to || (probe == *to && *te == End::Closed);
                    if after_from && before_to {
                        return s.value_probe(t, probe);
                    }
                }
                0.0
            }
            Compiled::Formula { expr, uses_t } => {
                use exmex::Express;
                let r = if *uses_t {
                    expr.eval(&[t])
                } else {
                    expr.eval(&[])
                };
                r.unwrap_or(f64::NAN)
            }
            Compiled::Noise { std, seed, hold } => {
                std * gaussian(*seed, (probe / hold).floor() as i64)
            }
            Compiled::Sum(terms) => terms.iter().map(|s| s.value_probe(t, probe)).sum(),
        }
    }

    /// An upper bound of `|value|` over `t ∈ [0, duration]` from the parameters alone, or
    /// `None` when there is none (a formula, or a signal holding one): such a signal must be
    /// sampled to know whether it stays finite.
    pub fn bound(&self, duration: f64) -> Option<f64> {
        Some(match self {
            Compiled::Constant(v) => v.abs(),
            Compiled::Step { before, after, .. } => before.abs().max(after.abs()),
            Compiled::Ramp { from, slope } => slope.abs() * (duration - from).max(0.0),
            Compiled::Sine { amplitude, .. } => amplitude.abs(),
            Compiled::Trapezoid { level, .. } => level.abs(),
            // Box–Muller on 53-bit uniforms: |N(0, 1)| ≤ sqrt(−2 ln 2⁻⁵⁴) < 9
            Compiled::Noise { std, .. } => 9.0 * std,
            Compiled::Formula { .. } => return None,
            Compiled::Piecewise(pieces) => pieces
                .iter()
                .map(|p| p.4.bound(duration))
                .try_fold(0.0f64, |acc, b| b.map(|b| acc.max(b)))?,
            Compiled::Sum(terms) => {
                let bounds = terms
                    .iter()
                    .map(|s| s.bound(duration))
                    .collect::<Option<Vec<f64>>>()?;
                // terms that are zero outside pairwise disjoint intervals never add up
                let mut supports = terms
                    .iter()
                    .map(Compiled::support)
                    .collect::<Option<Vec<(f64, f64)>>>()
                    .unwrap_or_default();
                supports.sort_by(|a, b| a.0.total_cmp(&b.0));
                let disjoint =
                    supports.len() == terms.len() && supports.windows(2).all(|w| w[0].1 < w[1].0);
                if disjoint {
                    bounds.iter().copied().fold(0.0, f64::max)
                } else {
                    bounds.iter().sum()
                }
            }
        })
    }

    /// A closed interval outside which the signal is exactly 0 (`None` when there is none
    /// known): a trapezoid's `[start, end]`, a sine's `[on, off]`.
    pub fn support(&self) -> Option<(f64, f64)> {
        match self {
            Compiled::Trapezoid { start, end, .. } => Some((*start, *end)),
            Compiled::Sine { on, off, .. } => Some((*on, *off)),
            _ => None,
        }
    }

    /// Value at `t` with the interval ends exactly as written.
    #[inline]
    pub fn value(&self, t: f64) -> f64 {
        self.value_probe(t, t)
    }

    /// Appends the time intervals on which this signal is rough (held noise jumps at every hold
    /// boundary, which are not switch times): an adaptive integrator cannot step across them, so
    /// fixed-step RK4 integrates there. Piece ends bound a piece's intervals.
    pub fn rough_intervals(&self, out: &mut Vec<(f64, f64)>) {
        match self {
            Compiled::Noise { .. } => out.push((f64::NEG_INFINITY, f64::INFINITY)),
            Compiled::Piecewise(pieces) => {
                for (from, to, _, _, s) in pieces {
                    let mut inner = Vec::new();
                    s.rough_intervals(&mut inner);
                    out.extend(
                        inner
                            .into_iter()
                            .map(|(a, b)| (a.max(*from), b.min(*to)))
                            .filter(|(a, b)| a < b),
                    );
                }
            }
            Compiled::Sum(terms) => terms.iter().for_each(|s| s.rough_intervals(out)),
            _ => {}
        }
    }

    /// Appends the hold grids of the held noise in this signal as `(from, to, hold)`: on
    /// `[from, to)` the signal may jump at every multiple `k · hold` (the noise value is a
    /// function of ⌊probe / hold⌋, so the grid is anchored at t = 0) and is smooth in between.
    /// The adaptive integrator makes these boundaries breakpoints, as switch times are
    /// (METHOD.md §7, integration). Piece ends bound a piece's grids, as in
    /// [`Compiled::rough_intervals`], which covers the same intervals.
    pub fn hold_grids(&self, out: &mut Vec<(f64, f64, f64)>) {
        match self {
            Compiled::Noise { hold, .. } => out.push((f64::NEG_INFINITY, f64::INFINITY, *hold)),
            Compiled::Piecewise(pieces) => {
                for (from, to, _, _, s) in pieces {
                    let mut inner = Vec::new();
                    s.hold_grids(&mut inner);
                    out.extend(
                        inner
                            .into_iter()
                            .map(|(a, b, h)| (a.max(*from), b.min(*to), h))
                            .filter(|(a, b, _)| a < b),
                    );
                }
            }
            Compiled::Sum(terms) => terms.iter().for_each(|s| s.hold_grids(out)),
            _ => {}
        }
    }

    /// Times where the signal (or its derivative) may jump: integrators put step edges there.
    pub fn switch_times(&self, out: &mut Vec<f64>) {
        match self {
            Compiled::Constant(_) | Compiled::Formula { .. } | Compiled::Noise { .. } => {}
            Compiled::Step { at, .. } => out.push(*at),
            Compiled::Ramp { from, .. } => out.push(*from),
            Compiled::Sine { on, off, ramp, .. } => out.extend([*on, on + ramp, off - ramp, *off]),
            Compiled::Trapezoid {
                start, end, ramp, ..
            } => out.extend([*start, start + ramp, end - ramp, *end]),
            Compiled::Piecewise(pieces) => {
                for (from, to, _, _, s) in pieces {
                    out.extend([*from, *to]);
                    s.switch_times(out);
                }
            }
            Compiled::Sum(terms) => terms.iter().for_each(|s| s.switch_times(out)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f1() -> Compiled {
        Signal::Piecewise {
            pieces: vec![Piece {
                from: 3.0,
                to: 10.0,
                from_end: End::Closed,
                to_end: End::Closed,
                signal: Box::new(Signal::Formula {
                    expr: "0.3*sin(t+2)*exp(t/5)".into(),
                }),
            }],
        }
        .compile()
        .unwrap()
    }

    #[test]
    fn fault_41_interval_ends_are_as_written() {
        let f = f1();
        let closed_form = |t: f64| 0.3 * (t + 2.0).sin() * (t / 5.0).exp();
        assert_eq!(f.value(2.999_999), 0.0);
        assert!((f.value(3.0) - closed_form(3.0)).abs() < 1e-15);
        assert!((f.value(10.0) - closed_form(10.0)).abs() < 1e-14);
        assert_eq!(f.value(10.000_001), 0.0);
        for k in 0..100 {
            let t = 3.0 + 0.07 * k as f64;
            assert!((f.value(t) - closed_form(t)).abs() < 1e-14);
        }
        let f2 = Signal::Piecewise {
            pieces: vec![
                Piece {
                    from: 12.0,
                    to: 15.0,
                    from_end: End::Closed,
                    to_end: End::Open,
                    signal: Box::new(Signal::Formula {
                        expr: "0.1*(t-1)".into(),
                    }),
                },
                Piece {
                    from: 15.0,
                    to: 18.0,
                    from_end: End::Closed,
                    to_end: End::Open,
                    signal: Box::new(Signal::Formula {
                        expr: "0.01*(t-1)".into(),
                    }),
                },
            ],
        }
        .compile()
        .unwrap();
        assert!((f2.value(12.0) - 1.1).abs() < 1e-15);
        assert!((f2.value(15.0) - 0.14).abs() < 1e-15);
        assert!((f2.value(14.999_999) - 0.1 * 13.999_999).abs() < 1e-12);
        assert_eq!(f2.value(18.0), 0.0);
        // an integrator step ending at t = 15 sees the left limit when probing inside it
        assert!((f2.value_probe(15.0, 14.9995) - 1.4).abs() < 1e-12);
    }

    #[test]
    fn sine_with_ramps_and_trapezoid() {
        let s = Signal::Sine {
            amplitude: 0.04,
            frequency_hz: 0.25,
            on: 1.0,
            off: 19.0,
            ramp: 1.0,
        }
        .compile()
        .unwrap();
        assert_eq!(s.value(0.5), 0.0);
        assert!(
            (s.value(10.0) - 0.04 * (2.0 * std::f64::consts::PI * 0.25 * 9.0).sin()).abs() < 1e-15
        );
        // the envelope is the smaller of the two raised-cosine ramps, everywhere (also when the
        // ramps meet in the middle)
        for (on, off, ramp) in [(1.0, 19.0, 1.0), (2.0, 4.0, 1.0), (0.0, 3.0, 0.7)] {
            let s = Signal::Sine {
                amplitude: 0.04,
                frequency_hz: 0.25,
                on,
                off,
                ramp,
            }
            .compile()
            .unwrap();
            for k in 0..=4000 {
                let t = on + (off - on) * k as f64 / 4000.0;
                let env = raised_cosine((t - on) / ramp).min(raised_cosine((off - t) / ramp));
                let want = 0.04 * env * (2.0 * std::f64::consts::PI * 0.25 * (t - on)).sin();
                assert!((s.value(t) - want).abs() < 1e-17, "t = {t}");
            }
        }
        let z = Signal::Trapezoid {
            level: 1.5,
            start: 5.0,
            end: 7.0,
            ramp: 0.5,
        }
        .compile()
        .unwrap();
        assert_eq!(
            (z.value(5.0), z.value(5.25), z.value(6.0), z.value(7.5)),
            (0.0, 0.75, 1.5, 0.0)
        );
    }

    #[test]
    fn seeded_noise_is_reproducible_held_and_standard() {
        let n = Signal::Noise {
            std: 0.5,
            seed: 7,
            hold: 1e-3,
        }
        .compile()
        .unwrap();
        // held over each interval, identical on re-evaluation, different across seeds
        assert_eq!(n.value(0.0101), n.value(0.0109));
        assert_eq!(n.value(0.25), n.value(0.25));
        let other = Signal::Noise {
            std: 0.5,
            seed: 8,
            hold: 1e-3,
        }
        .compile()
        .unwrap();
        assert_ne!(n.value(0.25), other.value(0.25));
        let samples: Vec<f64> = (0..20_000)
            .map(|k| n.value(k as f64 * 1e-3 + 5e-4))
            .collect();
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let var = samples.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / samples.len() as f64;
        assert!(
            mean.abs() < 0.02 && (var.sqrt() - 0.5).abs() < 0.02,
            "mean {mean}, std {}",
            var.sqrt()
        );
    }

    #[test]
    fn bad_signals_are_rejected() {
        assert!(Signal::Formula {
            expr: "sin(".into()
        }
        .compile()
        .is_err());
        assert!(Signal::Formula {
            expr: "x + t".into()
        }
        .compile()
        .is_err());
        assert!(Signal::Trapezoid {
            level: 1.0,
            start: 2.0,
            end: 1.0,
            ramp: 0.1
        }
        .compile()
        .is_err());
        assert!(Signal::Constant { value: f64::NAN }.compile().is_err());
    }

    fn formula(expr: &str) -> Result<Compiled, String> {
        Signal::Formula { expr: expr.into() }
            .compile()
            .map_err(|e| e.to_string())
    }

    /// The allow-list is exmex's: every function, constant and infix operator it names parses
    /// and computes what its name says.
    #[test]
    fn every_allowed_name_parses_and_means_what_it_says() {
        let x: f64 = 0.4;
        let want = |f: &str| match f {
            "abs" => x.abs(),
            "signum" => x.signum(),
            "sin" => x.sin(),
            "cos" => x.cos(),
            "tan" => x.tan(),
            "asin" => x.asin(),
            "acos" => x.acos(),
            "atan" => x.atan(),
            "sinh" => x.sinh(),
            "cosh" => x.cosh(),
            "tanh" => x.tanh(),
            "asinh" => x.asinh(),
            "acosh" => (x + 1.0).acosh(),
            "atanh" => x.atanh(),
            "floor" => x.floor(),
            "round" => x.round(),
            "ceil" => x.ceil(),
            "trunc" => x.trunc(),
            "fract" => x.fract(),
            "exp" => x.exp(),
            "sqrt" => x.sqrt(),
            "cbrt" => x.cbrt(),
            "ln" | "log" => x.ln(),
            "log2" => x.log2(),
            "log10" => x.log10(),
            other => panic!("no reference for {other}"),
        };
        for f in FORMULA_FUNCTIONS {
            let arg = if f == "acosh" { "t+1" } else { "t" };
            let c = formula(&format!("{f}({arg})")).unwrap();
            assert!((c.value(x) - want(f)).abs() < 1e-15, "{f}");
        }
        for (k, v) in [
            ("PI", std::f64::consts::PI),
            ("π", std::f64::consts::PI),
            ("E", std::f64::consts::E),
            ("e", std::f64::consts::E),
            ("TAU", std::f64::consts::TAU),
            ("τ", std::f64::consts::TAU),
        ] {
            assert_eq!(
                formula(&format!("2*{k}")).unwrap().value(0.0),
                2.0 * v,
                "{k}"
            );
        }
        assert_eq!(formula("t min 1").unwrap().value(3.0), 1.0);
        assert_eq!(formula("t max 1").unwrap().value(3.0), 3.0);
        assert_eq!(formula("1 atan2 t").unwrap().value(1.0), 1f64.atan2(1.0));
        assert_eq!(formula("(t+1)^2/4 - .5").unwrap().value(1.0), 0.5);
    }

    /// Unknown names, exponent notation and stray characters are refused before exmex sees
    /// them, with the position and the list of what is allowed (exmex alone says "wlog a
    /// number/variable cannot be on the right of a closing parenthesis").
    #[test]
    fn bad_formulas_say_what_is_wrong_and_what_is_allowed() {
        for (expr, want) in [
            ("foo(t)", "unknown name 'foo' at character 1"),
            ("0.3*sinus(t)", "unknown name 'sinus' at character 5"),
            ("x + t", "unknown name 'x' at character 1"),
            (
                "1e-3*t",
                "number '1' at character 1 is followed directly by 'e'",
            ),
            (
                "2t",
                "number '2' at character 1 is followed directly by 't'",
            ),
            ("1.2.3", "'1.2.3' at character 1 is not a number"),
            ("t, 1", "character ',' at character 2 is not allowed"),
            ("{t}", "character '{' at character 1 is not allowed"),
            ("", "empty formula"),
        ] {
            let e = formula(expr).unwrap_err();
            assert!(e.contains(want), "{expr}: {e}");
            assert!(e.contains("allowed: the variable t"), "{expr}: {e}");
        }
        let e = formula("sin(t").unwrap_err();
        assert!(e.contains("cannot parse") && e.contains("allowed:"), "{e}");
    }

    /// The 200 000-term formula is refused by its length before parsing (parsing it
    /// took over a minute); one at the limit, nested as deep as it can be, still parses.
    #[test]
    fn formula_size_is_bounded() {
        let huge = vec!["t"; 200_000].join("+");
        let started = std::time::Instant::now();
        let e = formula(&huge).unwrap_err();
        assert!(e.contains("399999 characters, at most 2000"), "{e}");
        assert!(e.len() < 200, "the message quotes only the start: {e}");
        assert!(started.elapsed().as_secs_f64() < 1.0);
        let depth = (MAX_FORMULA_CHARS - 1) / 5; // "sin(" + ")" per level, "t" inside
        let nested = format!("{}t{}", "sin(".repeat(depth), ")".repeat(depth));
        assert!(nested.chars().count() <= MAX_FORMULA_CHARS);
        let want = (0..depth).fold(0.5f64, |v, _| v.sin());
        assert!((formula(&nested).unwrap().value(0.5) - want).abs() < 1e-15);
        let pad = " ".repeat(MAX_FORMULA_CHARS - nested.chars().count());
        assert!(formula(&format!("{nested}{pad}")).is_ok());
        assert!(formula(&format!("{nested}{pad} ")).is_err());
    }

    /// `bound` holds: no value of a bounded signal exceeds it over [0, duration].
    #[test]
    fn bounds_bound_the_values() {
        let sigs = [
            Signal::Ramp {
                from: 2.0,
                slope: -0.5,
            },
            Signal::Sum {
                terms: vec![
                    Signal::Step {
                        at: 1.0,
                        before: 0.5,
                        after: -2.0,
                    },
                    Signal::Noise {
                        std: 0.1,
                        seed: 3,
                        hold: 0.01,
                    },
                ],
            },
        ];
        for s in sigs {
            let c = s.compile().unwrap();
            let b = c.bound(10.0).unwrap();
            for k in 0..=10_000 {
                assert!(c.value(k as f64 * 1e-3).abs() <= b);
            }
        }
        assert!(formula("t").unwrap().bound(10.0).is_none());
    }

    /// Pulses on disjoint supports never add up, so their sum is bounded by the largest; pulses
    /// that overlap (or touch) keep the sum of the bounds, which the values can reach.
    #[test]
    fn disjoint_pulses_are_bounded_by_the_largest() {
        let pulse = |level: f64, start: f64, end: f64| Signal::Trapezoid {
            level,
            start,
            end,
            ramp: 0.5,
        };
        let apart = Signal::Sum {
            terms: vec![pulse(1.5, 5.0, 7.0), pulse(-1.0, 13.0, 14.0)],
        }
        .compile()
        .unwrap();
        assert_eq!(apart.bound(20.0), Some(1.5));
        let peak = (0..=20_000)
            .map(|k| apart.value(k as f64 * 1e-3).abs())
            .fold(0.0, f64::max);
        assert!((peak - 1.5).abs() < 1e-12);
        let overlapping = Signal::Sum {
            terms: vec![pulse(1.5, 5.0, 7.0), pulse(1.0, 6.0, 8.0)],
        }
        .compile()
        .unwrap();
        assert_eq!(overlapping.bound(20.0), Some(2.5));
        let peak = (0..=20_000)
            .map(|k| overlapping.value(k as f64 * 1e-3))
            .fold(0.0, f64::max);
        assert!(
            (peak - 2.5).abs() < 1e-12,
            "the sum of bounds is reached: {peak}"
        );
        // touching supports count as overlapping (both are closed)
        let touching = Signal::Sum {
            terms: vec![pulse(1.5, 5.0, 7.0), pulse(1.0, 7.0, 8.0)],
        }
        .compile()
        .unwrap();
        assert_eq!(touching.bound(20.0), Some(2.5));
    }
}
