//! The observer + controller as it would run on an ECU (METHOD.md §3, §4): a fixed set of
//! matrices, a state `z`, and an `evaluate` that allocates nothing and does no I/O.
//!
//! `E ż = Σ_j μ̂_j (M_j z + B̄_j u_tot + N_j y)`, `x̂ = z + H y`, `f̂ = [0 I_s] x̂`,
//! `u = Σ_k μ̂_k K_k (y − D_f f̂)` (FTC), `Σ_k μ̂_k K_k y` (no FTC) or 0 (open loop), with the
//! premise `ξ̂ = φ(x̂, u_tot)` evaluated twice: with the known input alone, then with the known
//! input plus the first `u`. With rule-dependent outputs (METHOD.md §3d) the observer runs in
//! its x̂-form, `E ż = Σ_j μ̂_j [Ã_j x̂ + B̄_j u_tot + K_j (y − ŷ)]`,
//! `ŷ = Σ_l μ̂_l (C̃_l x̂_x + D̃_l u_tot) + D_f f̂`.

use crate::SimError;
use serde::{Deserialize, Serialize};
use tsmodel::{CompiledRules, PremiseMap, RuleBase};

/// The control law in the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Law {
    /// `u = Σ μ̂_k K_k (y − D_f f̂)`.
    Ftc,
    /// `u = Σ μ̂_k K_k y`.
    NoFtc,
    /// `u = 0`.
    OpenLoop,
}

/// Column-major dense block used by the runtime: `out += w A x` runs as one axpy per column,
/// which vectorises over the rows (the blocks here are a few rows by a few columns).
#[derive(Clone, Debug)]
struct Dense {
    rows: usize,
    v: Vec<f64>,
}

impl Dense {
    fn from(m: &nalgebra::DMatrix<f64>) -> Self {
        // nalgebra stores column-major too
        Self {
            rows: m.nrows(),
            v: m.as_slice().to_vec(),
        }
    }

    /// `out += w · self · x`.
    #[inline(always)]
    fn mul_add(&self, w: f64, x: &[f64], out: &mut [f64]) {
        // Blocks of up to six rows accumulate in registers with the row count known at compile
        // time; the vehicle's are 1, 2 and 4 rows.
        match self.rows {
            1 => self.mul_add_rows::<1>(w, x, out),
            2 => self.mul_add_rows::<2>(w, x, out),
            3 => self.mul_add_rows::<3>(w, x, out),
            4 => self.mul_add_rows::<4>(w, x, out),
            5 => self.mul_add_rows::<5>(w, x, out),
            6 => self.mul_add_rows::<6>(w, x, out),
            _ => {
                let out = &mut out[..self.rows];
                for (col, &xc) in self.v.chunks_exact(self.rows).zip(x) {
                    let s = w * xc;
                    for (o, a) in out.iter_mut().zip(col) {
                        *o += s * a;
                    }
                }
            }
        }
    }

    #[inline(always)]
    fn mul_add_rows<const R: usize>(&self, w: f64, x: &[f64], out: &mut [f64]) {
        let mut acc = [0.0; R];
        self.accumulate(x, &mut acc);
        for (o, a) in out[..R].iter_mut().zip(acc) {
            *o += w * a;
        }
    }

    /// `acc += self · x` for a block of exactly R rows.
    #[inline(always)]
    fn accumulate<const R: usize>(&self, x: &[f64], acc: &mut [f64; R]) {
        for (col, &xc) in self.v.chunks_exact(R).zip(x) {
            for (a, c) in acc.iter_mut().zip(col) {
                *a += c * xc;
            }
        }
    }
}

/// One observer rule premultiplied by T = E⁻¹: `T M_j`, `T B̄_j`, `T N_j`.
#[derive(Clone, Debug)]
struct ObserverRule {
    m: Dense,
    b: Dense,
    n: Dense,
}

/// The designed matrices the runtime runs (METHOD.md §3, §4), as plain data — what an ECU would
/// be flashed with. The caller builds it from a synthesis result; the runtime links no solver.
#[derive(Clone, Copy, Debug)]
pub struct DesignedLaw<'a> {
    /// T = E⁻¹ of the descriptor observer ((n+s) × (n+s)).
    pub t: &'a nalgebra::DMatrix<f64>,
    /// M_j per observer rule.
    pub m: &'a [nalgebra::DMatrix<f64>],
    /// B̄_j per observer rule.
    pub b_bar: &'a [nalgebra::DMatrix<f64>],
    /// N_j per observer rule.
    pub n: &'a [nalgebra::DMatrix<f64>],
    /// H ((n+s) × p): x̂ = z + H y.
    pub h: &'a nalgebra::DMatrix<f64>,
    /// Controller gains K_k (m × p), one per rule.
    pub k: &'a [nalgebra::DMatrix<f64>],
    /// A premise measured by fault-free sensors (METHOD.md §6a): `(states, rows)`, the states
    /// the premise uses are read as `x_{states[i]} = rows[i] · y` instead of taken from x̂, so
    /// the observer and the controller weigh their rules as the plant does. `None`: the
    /// premise is evaluated on x̂ (estimated).
    pub measured_premise: Option<(&'a [usize], &'a nalgebra::DMatrix<f64>)>,
    /// Rule-dependent outputs (METHOD.md §3d): the observer runs in its x̂-form with these
    /// matrices and `M_j`, `N_j` are not used. `None`: one common C.
    pub outputs: Option<DesignedOutputs<'a>>,
}

/// The §3d observer's matrices per rule (METHOD.md §3d).
#[derive(Clone, Copy, Debug)]
pub struct DesignedOutputs<'a> {
    /// Ã_j = diag(A_j, 0) ((n+s) × (n+s)).
    pub a_tilde: &'a [nalgebra::DMatrix<f64>],
    /// K_j ((n+s) × p).
    pub k: &'a [nalgebra::DMatrix<f64>],
    /// C̃_l (p × n).
    pub c: &'a [nalgebra::DMatrix<f64>],
    /// D̃_l (p × m).
    pub d: &'a [nalgebra::DMatrix<f64>],
}

/// One rule of the x̂-form observer: `T Ã_j`, `T K_j`, `C̃_j`, `D̃_j`.
#[derive(Clone, Debug)]
struct OutputRule {
    ta: Dense,
    tk: Dense,
    c: Dense,
    d: Dense,
}

/// The runtime observer/controller.
#[derive(Clone, Debug)]
pub struct ObserverController {
    rules: CompiledRules,
    n: usize,
    s: usize,
    p: usize,
    /// Per rule `T M_j`, `T B̄_j`, `T N_j`.
    rules_t: Vec<ObserverRule>,
    h: Dense,
    k: Vec<Dense>,
    df: Dense,
    /// The law used by [`ObserverController::evaluate`].
    pub law: Law,
    xhat: Vec<f64>,
    mu: Vec<f64>,
    u: Vec<f64>,
    u_tot: Vec<f64>,
    y_c: Vec<f64>,
    /// The measured premise's states and rows (`DesignedLaw::measured_premise`).
    measured: Option<(Vec<usize>, Dense)>,
    /// x̂ with the measured states overwritten: where the premise is evaluated.
    x_premise: Vec<f64>,
    /// The premises z_1 … z_p of a grid rule base (several premises).
    z_premises: Vec<f64>,
    /// The x̂-form observer's rules with rule-dependent outputs (§3d); empty otherwise.
    outputs: Vec<OutputRule>,
    /// y − ŷ (x̂-form only).
    innovation: Vec<f64>,
}

impl ObserverController {
    /// Builds the runtime from a design. The observer's matrices are premultiplied by T = E⁻¹ once.
    ///
    /// A design may come from a file, so every shape is checked against the rule base and
    /// `D_f` (p × s) before any product: `T` (n+s)×(n+s) with n ≥ 1; per rule `M_j`
    /// (n+s)×(n+s), `B̄_j` (n+s)×m, `N_j` (n+s)×p, `K_j` m×p with m ≥ 1; `H` (n+s)×p; every
    /// number finite. A mismatch is a [`SimError::Design`] naming the matrix.
    pub fn new(
        design: &DesignedLaw<'_>,
        rules: &RuleBase,
        df: &nalgebra::DMatrix<f64>,
        law: Law,
    ) -> Result<Self, SimError> {
        let r = rules.rules();
        let lists = [
            ("observer M", design.m.len()),
            ("observer N", design.n.len()),
            ("observer Bbar", design.b_bar.len()),
            ("controller K", design.k.len()),
        ];
        if let Some((what, len)) = lists.iter().find(|(_, len)| *len != r || r == 0) {
            return Err(SimError::Design(format!(
                "{r} rules but {len} matrices in {what}"
            )));
        }
        let ne = design.t.nrows();
        let (p, s) = df.shape();
        let m = design.k[0].nrows();
        let shape = |what: String, mat: &nalgebra::DMatrix<f64>, rows: usize, cols: usize| {
            if mat.shape() != (rows, cols) {
                Err(SimError::Design(format!(
                    "{what} is {}×{}, expected {rows}×{cols}",
                    mat.nrows(),
                    mat.ncols()
                )))
            } else if mat.iter().any(|v| !v.is_finite()) {
                Err(SimError::Design(format!(
                    "{what} holds a non-finite number"
                )))
            } else {
                Ok(())
            }
        };
        if ne <= s || m == 0 || p == 0 {
            return Err(SimError::Design(format!(
                "observer T is {}×{}, controller K_1 is {m}×{}, D_f is {p}×{s}: needs n + s > s, m ≥ 1, p ≥ 1",
                design.t.nrows(),
                design.t.ncols(),
                design.k[0].ncols()
            )));
        }
        shape("observer T".into(), design.t, ne, ne)?;
        shape("observer H".into(), design.h, ne, p)?;
        shape("D_f".into(), df, p, s)?;
        for j in 0..r {
            shape(format!("observer M_{}", j + 1), &design.m[j], ne, ne)?;
            shape(format!("observer Bbar_{}", j + 1), &design.b_bar[j], ne, m)?;
            shape(format!("observer N_{}", j + 1), &design.n[j], ne, p)?;
            shape(format!("controller K_{}", j + 1), &design.k[j], m, p)?;
        }
        let n = ne - s;
        let measured = match design.measured_premise {
            None => None,
            Some((states, rows)) => {
                shape("measured premise rows".into(), rows, states.len(), p)?;
                if let Some(&j) = states.iter().find(|&&j| j >= n) {
                    return Err(SimError::Design(format!(
                        "measured premise: state {} of {n}",
                        j + 1
                    )));
                }
                Some((states.to_vec(), Dense::from(rows)))
            }
        };
        let t = design.t;
        let outputs = match design.outputs {
            None => Vec::new(),
            Some(o) => {
                for (what, len) in [
                    ("output A~", o.a_tilde.len()),
                    ("output K", o.k.len()),
                    ("output C~", o.c.len()),
                    ("output D~", o.d.len()),
                ] {
                    if len != r {
                        return Err(SimError::Design(format!(
                            "{r} rules but {len} matrices in {what}"
                        )));
                    }
                }
                let mut rules_out = Vec::with_capacity(r);
                for j in 0..r {
                    shape(format!("observer A~_{}", j + 1), &o.a_tilde[j], ne, ne)?;
                    shape(format!("observer K_{}", j + 1), &o.k[j], ne, p)?;
                    shape(format!("observer C~_{}", j + 1), &o.c[j], p, n)?;
                    shape(format!("observer D~_{}", j + 1), &o.d[j], p, m)?;
                    rules_out.push(OutputRule {
                        ta: Dense::from(&(t * &o.a_tilde[j])),
                        tk: Dense::from(&(t * &o.k[j])),
                        c: Dense::from(&o.c[j]),
                        d: Dense::from(&o.d[j]),
                    });
                }
                rules_out
            }
        };
        Ok(Self {
            rules: CompiledRules::new(rules),
            n,
            s,
            p,
            rules_t: (0..r)
                .map(|j| ObserverRule {
                    m: Dense::from(&(t * &design.m[j])),
                    b: Dense::from(&(t * &design.b_bar[j])),
                    n: Dense::from(&(t * &design.n[j])),
                })
                .collect(),
            h: Dense::from(design.h),
            k: design.k.iter().map(Dense::from).collect(),
            df: Dense::from(df),
            law,
            xhat: vec![0.0; ne],
            mu: vec![0.0; r],
            u: vec![0.0; m],
            u_tot: vec![0.0; m],
            y_c: vec![0.0; p],
            measured,
            x_premise: vec![0.0; n],
            z_premises: vec![0.0; rules.premises()],
            outputs,
            innovation: vec![0.0; p],
        })
    }

    /// Observer state dimension n + s.
    pub fn state_len(&self) -> usize {
        self.n + self.s
    }

    /// Plant states n.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Outputs p the runtime reads.
    pub fn p(&self) -> usize {
        self.p
    }

    /// Control inputs m the runtime writes.
    pub fn m(&self) -> usize {
        self.u.len()
    }

    /// The last estimate `x̂ = [x̂_x; f̂]`.
    pub fn xhat(&self) -> &[f64] {
        &self.xhat
    }

    /// The last fault estimate f̂.
    pub fn fhat(&self) -> &[f64] {
        &self.xhat[self.n..]
    }

    /// The last controller output u.
    pub fn u(&self) -> &[f64] {
        &self.u
    }

    /// The last estimated-premise weights μ̂.
    pub fn mu(&self) -> &[f64] {
        &self.mu
    }

    /// The law's u from y and the current μ̂, f̂; `u_tot = u_ext + u`.
    #[inline(always)]
    fn control(&mut self, y: &[f64], u_ext: &[f64]) {
        for v in self.u.iter_mut() {
            *v = 0.0;
        }
        if self.law != Law::OpenLoop {
            for (c, &v) in self.y_c.iter_mut().zip(y) {
                *c = v;
            }
            if self.law == Law::Ftc {
                // y_c = y − D_f f̂
                self.df.mul_add(-1.0, &self.xhat[self.n..], &mut self.y_c);
            }
            for (kk, &mu) in self.k.iter().zip(&self.mu) {
                kk.mul_add(mu, &self.y_c, &mut self.u);
            }
        }
        for ((t, &e), &v) in self.u_tot.iter_mut().zip(u_ext).zip(&self.u) {
            *t = e + v;
        }
    }

    /// `ż = Σ_j μ̂_j (T M_j z + T B̄_j u_tot + T N_j y)` with the R = n + s rows in registers.
    #[inline(always)]
    fn observer_rules<const R: usize>(&self, z: &[f64], y: &[f64], zdot: &mut [f64]) {
        for (rule, &w) in self.rules_t.iter().zip(&self.mu) {
            let mut acc = [0.0; R];
            rule.m.accumulate(z, &mut acc);
            rule.b.accumulate(&self.u_tot, &mut acc);
            rule.n.accumulate(y, &mut acc);
            for (o, a) in zdot[..R].iter_mut().zip(acc) {
                *o += w * a;
            }
        }
    }

    /// The x̂-form observer (METHOD.md §3d): `ż = Σ_j μ̂_j [T Ã_j x̂ + T B̄_j u_tot + T K_j (y − ŷ)]`,
    /// `ŷ = Σ_l μ̂_l (C̃_l x̂_x + D̃_l u_tot) + D_f f̂`, with x̂, μ̂ and u_tot of this evaluation.
    fn observer_xhat_form(&mut self, y: &[f64], zdot: &mut [f64]) {
        self.innovation.copy_from_slice(y);
        self.df
            .mul_add(-1.0, &self.xhat[self.n..], &mut self.innovation);
        for (rule, &w) in self.outputs.iter().zip(&self.mu) {
            rule.c
                .mul_add(-w, &self.xhat[..self.n], &mut self.innovation);
            rule.d.mul_add(-w, &self.u_tot, &mut self.innovation);
        }
        for ((rule, out), &w) in self.rules_t.iter().zip(&self.outputs).zip(&self.mu) {
            out.ta.mul_add(w, &self.xhat, zdot);
            rule.b.mul_add(w, &self.u_tot, zdot);
            out.tk.mul_add(w, &self.innovation, zdot);
        }
    }

    /// One evaluation: from observer state `z`, measurement `y` and known input `u_ext`, computes
    /// u, x̂, f̂, μ̂ (read them with the accessors) and writes `ż` into `zdot`. No allocation.
    #[inline]
    pub fn evaluate(
        &mut self,
        premise: &impl PremiseMap,
        z: &[f64],
        y: &[f64],
        u_ext: &[f64],
        zdot: &mut [f64],
    ) -> Result<(), SimError> {
        debug_assert_eq!(z.len(), self.n + self.s);
        debug_assert_eq!(y.len(), self.p);
        for (e, &v) in self.xhat.iter_mut().zip(z) {
            *e = v;
        }
        self.h.mul_add(1.0, y, &mut self.xhat);
        // the premise's state: x̂, with the measured states read from the sensors (§6a)
        self.x_premise.copy_from_slice(&self.xhat[..self.n]);
        if let Some((states, rows)) = &self.measured {
            for (i, &j) in states.iter().enumerate() {
                self.x_premise[j] = (0..self.p).map(|c| rows.v[c * rows.rows + i] * y[c]).sum();
            }
        }
        // First premise with the known input alone, then with the known input plus that u.
        if self.z_premises.len() > 1 {
            // a grid rule base: every premise, twice as below
            if premise.premise_count() != self.z_premises.len() {
                return Err(SimError::Runtime(format!(
                    "the premise map gives {} premises, the rule base has {}",
                    premise.premise_count(),
                    self.z_premises.len()
                )));
            }
            for pass in 0..2 {
                let u = if pass == 0 { u_ext } else { &self.u_tot };
                premise.premises_into(&self.x_premise, u, &mut self.z_premises);
                self.rules
                    .weights_at(&self.z_premises, &mut self.mu)
                    .map_err(|e| SimError::Runtime(e.to_string()))?;
                self.control(y, u_ext);
            }
        } else {
            let part = premise.state_part(&self.x_premise);
            let xi = premise.premise_with(part, &self.x_premise, u_ext);
            self.rules
                .weights_into(xi, &mut self.mu)
                .map_err(|e| SimError::Runtime(e.to_string()))?;
            self.control(y, u_ext);
            let xi = premise.premise_with(part, &self.x_premise, &self.u_tot);
            self.rules
                .weights_into(xi, &mut self.mu)
                .map_err(|e| SimError::Runtime(e.to_string()))?;
            self.control(y, u_ext);
        }
        for v in zdot.iter_mut() {
            *v = 0.0;
        }
        if !self.outputs.is_empty() {
            self.observer_xhat_form(y, zdot);
            return Ok(());
        }
        match self.n + self.s {
            2 => self.observer_rules::<2>(z, y, zdot),
            3 => self.observer_rules::<3>(z, y, zdot),
            4 => self.observer_rules::<4>(z, y, zdot),
            5 => self.observer_rules::<5>(z, y, zdot),
            6 => self.observer_rules::<6>(z, y, zdot),
            _ => {
                for (rule, &w) in self.rules_t.iter().zip(&self.mu) {
                    rule.m.mul_add(w, z, zdot);
                    rule.b.mul_add(w, &self.u_tot, zdot);
                    rule.n.mul_add(w, y, zdot);
                }
            }
        }
        Ok(())
    }
}
