//! The observer + controller as it would run on an ECU (METHOD.md §3, §4): a fixed set of
//! matrices, a state `z`, and an `evaluate` that allocates nothing and does no I/O.
//!
//! `E ż = Σ_j μ̂_j (M_j z + B̄_j u_tot + N_j y)`, `x̂ = z + H y`, `f̂ = [0 I_s] x̂`,
//! `u = Σ_k μ̂_k K_k (y − D_f f̂)` (FTC), `Σ_k μ̂_k K_k y` (no FTC) or 0 (open loop), with the
//! premise `ξ̂ = φ(x̂, u_tot)` evaluated twice: with the known input alone, then with the known
//! input plus the first `u`.

use crate::SimError;
use serde::{Deserialize, Serialize};
use synth::controller::ControllerDesign;
use synth::observer::ObserverDesign;
use tsmodel::{PremiseMap, RuleBase};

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

/// Row-major dense block used by the runtime.
#[derive(Clone, Debug)]
struct Dense {
    rows: usize,
    cols: usize,
    v: Vec<f64>,
}

impl Dense {
    fn from(m: &nalgebra::DMatrix<f64>) -> Self {
        let (rows, cols) = m.shape();
        Self {
            rows,
            cols,
            v: (0..rows * cols).map(|k| m[(k / cols, k % cols)]).collect(),
        }
    }

    /// `out += w · self · x`.
    #[inline]
    fn mul_add(&self, w: f64, x: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate().take(self.rows) {
            let row = &self.v[i * self.cols..(i + 1) * self.cols];
            *o += w * row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
    }
}

/// The runtime observer/controller.
#[derive(Clone, Debug)]
pub struct ObserverController {
    rules: RuleBase,
    n: usize,
    s: usize,
    m: usize,
    p: usize,
    tm: Vec<Dense>,
    tb: Vec<Dense>,
    tn: Vec<Dense>,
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
}

impl ObserverController {
    /// Builds the runtime from a design. The observer's matrices are premultiplied by T = E⁻¹ once.
    pub fn new(
        observer: &ObserverDesign,
        controller: &ControllerDesign,
        rules: &RuleBase,
        df: &nalgebra::DMatrix<f64>,
        law: Law,
    ) -> Result<Self, SimError> {
        let r = rules.rules();
        if observer.m.len() != r || controller.k.len() != r {
            return Err(SimError::Design(format!(
                "{r} rules, {} observer and {} controller rules",
                observer.m.len(),
                controller.k.len()
            )));
        }
        let ne = observer.t.nrows();
        let (p, s) = df.shape();
        if ne <= s || observer.h.shape() != (ne, p) {
            return Err(SimError::Design(format!(
                "observer H is {}×{}, expected {ne}×{p}",
                observer.h.nrows(),
                observer.h.ncols()
            )));
        }
        let n = ne - s;
        let m = controller.k[0].nrows();
        let t = &observer.t;
        Ok(Self {
            rules: rules.clone(),
            n,
            s,
            m,
            p,
            tm: observer.m.iter().map(|mj| Dense::from(&(t * mj))).collect(),
            tb: observer
                .b_bar
                .iter()
                .map(|bj| Dense::from(&(t * bj)))
                .collect(),
            tn: observer.n.iter().map(|nj| Dense::from(&(t * nj))).collect(),
            h: Dense::from(&observer.h),
            k: controller.k.iter().map(Dense::from).collect(),
            df: Dense::from(df),
            law,
            xhat: vec![0.0; ne],
            mu: vec![0.0; r],
            u: vec![0.0; m],
            u_tot: vec![0.0; m],
            y_c: vec![0.0; p],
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

    fn control(&mut self, y: &[f64]) {
        self.u.iter_mut().for_each(|v| *v = 0.0);
        if self.law == Law::OpenLoop {
            return;
        }
        self.y_c.copy_from_slice(y);
        if self.law == Law::Ftc {
            // y_c = y − D_f f̂
            let (n, s) = (self.n, self.s);
            for i in 0..self.p {
                let row = &self.df.v[i * s..(i + 1) * s];
                self.y_c[i] -= row
                    .iter()
                    .zip(&self.xhat[n..])
                    .map(|(a, b)| a * b)
                    .sum::<f64>();
            }
        }
        for (k, kk) in self.k.iter().enumerate() {
            kk.mul_add(self.mu[k], &self.y_c, &mut self.u);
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
        self.xhat.copy_from_slice(z);
        self.h.mul_add(1.0, y, &mut self.xhat);
        // First premise with the known input alone, then with the known input plus that u.
        let xi = premise.premise(&self.xhat[..self.n], u_ext);
        self.rules
            .weights_into(xi, &mut self.mu)
            .map_err(|e| SimError::Runtime(e.to_string()))?;
        self.control(y);
        for i in 0..self.m {
            self.u_tot[i] = u_ext[i] + self.u[i];
        }
        let xi = premise.premise(&self.xhat[..self.n], &self.u_tot);
        self.rules
            .weights_into(xi, &mut self.mu)
            .map_err(|e| SimError::Runtime(e.to_string()))?;
        self.control(y);
        for i in 0..self.m {
            self.u_tot[i] = u_ext[i] + self.u[i];
        }
        zdot.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..self.mu.len() {
            let w = self.mu[j];
            self.tm[j].mul_add(w, z, zdot);
            self.tb[j].mul_add(w, &self.u_tot, zdot);
            self.tn[j].mul_add(w, y, zdot);
        }
        Ok(())
    }
}
