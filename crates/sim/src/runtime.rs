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
    #[inline(always)]
    fn mul_add(&self, w: f64, x: &[f64], out: &mut [f64]) {
        debug_assert!(out.len() >= self.rows && x.len() >= self.cols);
        for (o, row) in out.iter_mut().zip(self.v.chunks_exact(self.cols)) {
            let mut acc = 0.0;
            for (a, b) in row.iter().zip(x) {
                acc += a * b;
            }
            *o += w * acc;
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
    /// Per rule `[T M_j, T B̄_j, T N_j]`, applied to `[z; u_tot; y]` in one product.
    g: Vec<Dense>,
    input: Vec<f64>,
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
            g: (0..r)
                .map(|j| {
                    let blocks = [
                        t * &observer.m[j],
                        t * &observer.b_bar[j],
                        t * &observer.n[j],
                    ];
                    let cols: usize = blocks.iter().map(|b| b.ncols()).sum();
                    let mut stacked = nalgebra::DMatrix::zeros(ne, cols);
                    let mut c0 = 0;
                    for b in &blocks {
                        stacked.view_mut((0, c0), b.shape()).copy_from(b);
                        c0 += b.ncols();
                    }
                    Dense::from(&stacked)
                })
                .collect(),
            input: vec![0.0; ne + m + p],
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
        let ne = self.n + self.s;
        self.input[..ne].copy_from_slice(z);
        self.input[ne..ne + self.m].copy_from_slice(&self.u_tot);
        self.input[ne + self.m..].copy_from_slice(y);
        zdot.iter_mut().for_each(|v| *v = 0.0);
        for (g, &w) in self.g.iter().zip(&self.mu) {
            g.mul_add(w, &self.input, zdot);
        }
        Ok(())
    }
}
