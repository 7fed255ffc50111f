//! Integrators over a piecewise-smooth right-hand side: fixed-step classical RK4 and an adaptive
//! Dormand–Prince 5(4), both segmented so no step ever crosses a switch time.
//!
//! Written here rather than taken from `ode_solvers`: the right-hand side needs the segment's
//! interior probe time (to evaluate switching signals from the correct side), the state is a plain
//! slice of run-time length, and both methods must share allocation-free scratch buffers.

use crate::SimError;

/// A right-hand side `ẇ = F(t, w)`; `probe` is a time strictly inside the current segment.
pub trait System {
    /// State length.
    fn state_len(&self) -> usize;
    /// Writes `F(t, w)` into `dw`.
    fn rhs(&mut self, t: f64, probe: f64, w: &[f64], dw: &mut [f64]) -> Result<(), SimError>;
}

/// Counters of an integration.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Accepted steps.
    pub steps: usize,
    /// Rejected steps (adaptive only).
    pub rejected: usize,
}

/// Scratch for the integrators (allocated once per run). It also carries the first-same-as-last
/// state: when [`Scratch::first_ready`] is true, [`Scratch::first`] holds `F(t, w)` at the current
/// `(t, w)`, valid for the probe side of the next step, and the next step re-uses it instead of
/// evaluating it again.
pub struct Scratch {
    k: [Vec<f64>; 7],
    tmp: Vec<f64>,
    first_ready: bool,
    dense: DenseStep,
}

/// The continuous extension of an accepted Dormand–Prince step, fourth order over the whole
/// step (Hairer, Nørsett & Wanner, Solving ODEs I, §II.6; Shampine 1986):
/// `w(t0 + θh) = r1 + θ (r2 + (1 − θ) (r3 + θ (r4 + (1 − θ) r5)))`. It costs no right-hand side,
/// so samples need not cut the steps.
pub struct DenseStep {
    t0: f64,
    h: f64,
    r: [Vec<f64>; 5],
}

impl DenseStep {
    /// Start of the step.
    pub fn t0(&self) -> f64 {
        self.t0
    }

    /// End of the step.
    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }

    /// The interpolated state at `t` in `[t0, t1]`.
    pub fn at(&self, t: f64, out: &mut [f64]) {
        let th = (t - self.t0) / self.h;
        let th1 = 1.0 - th;
        let [r1, r2, r3, r4, r5] = &self.r;
        for i in 0..out.len() {
            out[i] = r1[i] + th * (r2[i] + th1 * (r3[i] + th * (r4[i] + th1 * r5[i])));
        }
    }
}

impl Scratch {
    /// Buffers for a state of length `n`.
    pub fn new(n: usize) -> Self {
        Self {
            k: std::array::from_fn(|_| vec![0.0; n]),
            tmp: vec![0.0; n],
            first_ready: false,
            dense: DenseStep {
                t0: 0.0,
                h: 1.0,
                r: std::array::from_fn(|_| vec![0.0; n]),
            },
        }
    }

    /// Whether [`Scratch::first`] holds `F(t, w)` at the current point. After
    /// [`dp45_segment`] it does; after [`rk4_segment`] it does not.
    pub fn first_ready(&self) -> bool {
        self.first_ready
    }

    /// The buffer of `F(t, w)` at the current point.
    pub fn first(&self) -> &[f64] {
        &self.k[0]
    }

    /// Evaluates `F(t, w)` with `probe` into the first buffer and marks it ready for a next step
    /// whose probe side gives the same signal values (`reusable`).
    pub fn evaluate_first(
        &mut self,
        sys: &mut impl System,
        t: f64,
        probe: f64,
        w: &[f64],
        reusable: bool,
        stats: &mut Stats,
    ) -> Result<(), SimError> {
        sys.rhs(t, probe, w, &mut self.k[0])?;
        stats.rhs_evaluations += 1;
        self.first_ready = reusable;
        Ok(())
    }

    /// Forgets the stored `F(t, w)` (the next step starts on the other side of a switch).
    pub fn invalidate_first(&mut self) {
        self.first_ready = false;
    }
}

/// One classical RK4 step of size `h` from `t` (the step lies inside one segment).
pub fn rk4_step(
    sys: &mut impl System,
    t: f64,
    h: f64,
    w: &mut [f64],
    sc: &mut Scratch,
    stats: &mut Stats,
) -> Result<(), SimError> {
    let probe = t + 0.5 * h;
    let n = w.len();
    let [k1, k2, k3, k4, ..] = &mut sc.k;
    if !std::mem::take(&mut sc.first_ready) {
        sys.rhs(t, probe, w, k1)?;
        stats.rhs_evaluations += 1;
    }
    for i in 0..n {
        sc.tmp[i] = w[i] + 0.5 * h * k1[i];
    }
    sys.rhs(t + 0.5 * h, probe, &sc.tmp, k2)?;
    for i in 0..n {
        sc.tmp[i] = w[i] + 0.5 * h * k2[i];
    }
    sys.rhs(t + 0.5 * h, probe, &sc.tmp, k3)?;
    for i in 0..n {
        sc.tmp[i] = w[i] + h * k3[i];
    }
    sys.rhs(t + h, probe, &sc.tmp, k4)?;
    for i in 0..n {
        w[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    stats.rhs_evaluations += 3;
    stats.steps += 1;
    Ok(())
}

/// Fixed-step RK4 from `t0` to `t1` with nominal step `h`: the last step is shortened to land on
/// `t1` (callers pass segment ends).
pub fn rk4_segment(
    sys: &mut impl System,
    t0: f64,
    t1: f64,
    h: f64,
    w: &mut [f64],
    sc: &mut Scratch,
    stats: &mut Stats,
) -> Result<(), SimError> {
    let steps = ((t1 - t0) / h - 1e-9).ceil().max(1.0) as usize;
    let hh = (t1 - t0) / steps as f64;
    for k in 0..steps {
        rk4_step(sys, t0 + k as f64 * hh, hh, w, sc, stats)?;
    }
    Ok(())
}

// Dormand–Prince 5(4) tableau.
const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

// Dense-output weights of Dormand–Prince (Shampine 1986), for k1, k3 … k7 (k2's is 0).
const D: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

/// Adaptive Dormand–Prince 5(4) from `t0` to `t1` (one smooth segment) with relative and
/// absolute tolerances; `h` carries the step-size guess in and out (a step shortened to land
/// on `t1` does not shrink it). First same as last: the seventh stage of an accepted step is
/// the first of the next, and at return [`Scratch::first`] holds `F(t1, w)`. After every
/// accepted step `on_step` gets the system and the step's [`DenseStep`] (for samples inside
/// it); if it evaluates the system, the stored first stage stays valid.
#[allow(clippy::too_many_arguments)]
pub fn dp45_segment<S: System>(
    sys: &mut S,
    t0: f64,
    t1: f64,
    rtol: f64,
    atol: f64,
    h: &mut f64,
    w: &mut [f64],
    sc: &mut Scratch,
    stats: &mut Stats,
    on_step: &mut impl FnMut(&mut S, &DenseStep) -> Result<(), SimError>,
) -> Result<(), SimError> {
    let n = w.len();
    let probe = 0.5 * (t0 + t1);
    let mut t = t0;
    let h_min = 1e-12 * (1.0 + t1.abs());
    while t < t1 - 1e-14 * (1.0 + t1.abs()) {
        let clipped = t1 - t < *h;
        let step = h.min(t1 - t);
        if !sc.first_ready {
            sys.rhs(t, probe, w, &mut sc.k[0])?;
            stats.rhs_evaluations += 1;
            sc.first_ready = true;
        }
        for s in 1..7 {
            for i in 0..n {
                let mut acc = w[i];
                for (j, a) in A[s].iter().enumerate().take(s) {
                    acc += step * a * sc.k[j][i];
                }
                sc.tmp[i] = acc;
            }
            let (head, tail) = sc.k.split_at_mut(s);
            let _ = head;
            sys.rhs(t + C[s] * step, probe, &sc.tmp, &mut tail[0])?;
        }
        stats.rhs_evaluations += 6;
        // error estimate; stage 7 input (tmp) is the 5th-order solution
        // Hairer's scaled RMS norm of the embedded error estimate (as in dopri5)
        let mut err2 = 0.0f64;
        for i in 0..n {
            let e: f64 = (0..7).map(|s| E[s] * sc.k[s][i]).sum::<f64>() * step;
            let scale = atol + rtol * w[i].abs().max(sc.tmp[i].abs());
            err2 += (e / scale).powi(2);
        }
        let err = (err2 / n as f64).sqrt();
        if !err.is_finite() {
            return Err(SimError::Integration(format!(
                "non-finite state near t = {t:.6}"
            )));
        }
        if err <= 1.0 {
            let d = &mut sc.dense;
            d.t0 = t;
            d.h = step;
            let [r1, r2, r3, r4, r5] = &mut d.r;
            let k = &sc.k;
            for i in 0..n {
                let dy = sc.tmp[i] - w[i];
                let bspl = step * k[0][i] - dy;
                r1[i] = w[i];
                r2[i] = dy;
                r3[i] = bspl;
                r4[i] = dy - step * k[6][i] - bspl;
                r5[i] = step
                    * (D[0] * k[0][i]
                        + D[2] * k[2][i]
                        + D[3] * k[3][i]
                        + D[4] * k[4][i]
                        + D[5] * k[5][i]
                        + D[6] * k[6][i]);
            }
            t += step;
            w.copy_from_slice(&sc.tmp);
            sc.k.swap(0, 6);
            stats.steps += 1;
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            *h = if clipped {
                h.max(step * factor)
            } else {
                step * factor
            };
            on_step(sys, &sc.dense)?;
        } else {
            stats.rejected += 1;
            *h = step * (0.9 * err.powf(-0.25)).clamp(0.1, 0.9);
            if *h < h_min {
                return Err(SimError::Integration(format!(
                    "step size underflow near t = {t:.6}"
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẋ = A x with A = [[0, 1], [−2, −0.3]]; exact solution by the matrix exponential.
    struct Linear;
    impl System for Linear {
        fn state_len(&self) -> usize {
            2
        }
        fn rhs(&mut self, _t: f64, _p: f64, w: &[f64], dw: &mut [f64]) -> Result<(), SimError> {
            dw[0] = w[1];
            dw[1] = -2.0 * w[0] - 0.3 * w[1];
            Ok(())
        }
    }

    fn exact(t: f64) -> [f64; 2] {
        let a = nalgebra::DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -0.3]) * t;
        let e = a.exp();
        [e[(0, 0)], e[(1, 0)]]
    }

    fn rk4_error(h: f64) -> f64 {
        let mut w = [1.0, 0.0];
        let mut sc = Scratch::new(2);
        let mut st = Stats::default();
        rk4_segment(&mut Linear, 0.0, 2.0, h, &mut w, &mut sc, &mut st).unwrap();
        let x = exact(2.0);
        (w[0] - x[0]).abs().max((w[1] - x[1]).abs())
    }

    #[test]
    fn rk4_is_fourth_order() {
        let ratio = rk4_error(0.02) / rk4_error(0.01);
        assert!((ratio - 16.0).abs() < 0.8, "error ratio {ratio}");
    }

    /// Error of the dense output at mid-step after one step of size h.
    fn dense_error(h: f64) -> f64 {
        let mut w = [1.0, 0.0];
        let mut sc = Scratch::new(2);
        let mut st = Stats::default();
        let mut hh = h;
        let mut mid = [0.0; 2];
        dp45_segment(
            &mut Linear,
            0.0,
            h,
            1e3,
            1e3,
            &mut hh,
            &mut w,
            &mut sc,
            &mut st,
            &mut |_, step| {
                step.at(0.5 * h, &mut mid);
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(st.steps, 1);
        let x = exact(0.5 * h);
        (mid[0] - x[0]).abs().max((mid[1] - x[1]).abs())
    }

    #[test]
    fn dense_output_is_fourth_order_and_exact_at_the_ends() {
        // a 4th-order interpolant has local error O(h^5): ratio 32 when h halves
        let ratio = dense_error(0.2) / dense_error(0.1);
        assert!((ratio - 32.0).abs() < 4.0, "dense error ratio {ratio}");
        let mut w = [1.0, 0.0];
        let mut sc = Scratch::new(2);
        let (mut st, mut hh) = (Stats::default(), 0.1);
        let mut ends = [[0.0; 2]; 2];
        dp45_segment(
            &mut Linear,
            0.0,
            0.1,
            1e3,
            1e3,
            &mut hh,
            &mut w,
            &mut sc,
            &mut st,
            &mut |_, step| {
                step.at(step.t0(), &mut ends[0]);
                step.at(step.t1(), &mut ends[1]);
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(ends[0], [1.0, 0.0]);
        assert!((ends[1][0] - w[0]).abs() < 1e-16 && (ends[1][1] - w[1]).abs() < 1e-16);
    }

    #[test]
    fn dp45_meets_its_tolerance() {
        let mut w = [1.0, 0.0];
        let mut sc = Scratch::new(2);
        let mut st = Stats::default();
        let mut h = 0.01;
        dp45_segment(
            &mut Linear,
            0.0,
            2.0,
            1e-10,
            1e-12,
            &mut h,
            &mut w,
            &mut sc,
            &mut st,
            &mut |_, _| Ok(()),
        )
        .unwrap();
        let x = exact(2.0);
        assert!(
            (w[0] - x[0]).abs() < 1e-8 && (w[1] - x[1]).abs() < 1e-8,
            "{w:?} vs {x:?}"
        );
        assert!(st.steps > 5);
        // first same as last: one initial evaluation, then six per attempted step
        assert_eq!(st.rhs_evaluations, 1 + 6 * (st.steps + st.rejected));
        assert!(sc.first_ready());
        let mut f = [0.0; 2];
        Linear.rhs(2.0, 2.0, &w, &mut f).unwrap();
        assert_eq!(sc.first(), &f[..]);
    }
}
