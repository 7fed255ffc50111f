//! The switched loop's vertex model (METHOD.md §10c) against the runtime bank: shared by the
//! small-plant test (sim) and the vehicle test (pipeline, which includes this file by path).
//!
//! With frozen weights (a constant premise) the runtime's observer equations are linear with
//! constant y and u over a step, so one RK4 step of length δ from z is exactly
//! `z + c₁δ + c₂δ² + c₃δ³ + c₄δ⁴` with `c₁ = ż`: four steps of different δ give the runtime's
//! own vector field ż exactly (a 4×4 Vandermonde solve), with no discretisation error.

use nalgebra::{DMatrix, DVector};
use sim::bank::ObserverBank;
use synth::bank::{switched_mode_matrix, PairWeights, SwitchedLoop};
use tsmodel::PremiseMap;

/// `ż_k` of every observer as the runtime computes it at states `z`, output `y`, input `u`.
pub fn runtime_zdot(
    bank: &ObserverBank,
    h: &[&DMatrix<f64>],
    premise: &impl PremiseMap,
    z: &[DVector<f64>],
    y: &[f64],
    u: &[f64],
) -> Vec<DVector<f64>> {
    let deltas = [0.01, 0.02, 0.03, 0.04];
    let mut incr: Vec<Vec<DVector<f64>>> = Vec::new();
    for &d in &deltas {
        let mut b = bank.clone();
        for (k, zk) in z.iter().enumerate() {
            b.set_state(k, zk.as_slice()).unwrap();
        }
        b.step(premise, y, u, d).unwrap();
        b.observe(y).unwrap();
        let yv = DVector::from_column_slice(y);
        incr.push(
            z.iter()
                .enumerate()
                .map(|(k, zk)| DVector::from_column_slice(b.estimate_of(k)) - h[k] * &yv - zk)
                .collect(),
        );
    }
    let vander = DMatrix::from_fn(4, 4, |i, j| deltas[i].powi(j as i32 + 1));
    let lu = vander.lu();
    z.iter()
        .enumerate()
        .map(|(k, zk)| {
            let mut out = DVector::zeros(zk.len());
            for i in 0..zk.len() {
                let rhs = DVector::from_fn(4, |q, _| incr[q][k][i]);
                out[i] = lu.solve(&rhs).unwrap()[0];
            }
            out
        })
        .collect()
}

/// The true plant at one vertex: `ẋ = A_v x + B_v u`, `y = C_v x + D_v u` (fault-free).
pub struct VertexPlant {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
}

/// What one comparison needs: the loop, the runtime, the observers' `T Ī` and `H`.
pub struct Setup<'a> {
    pub lp: SwitchedLoop<'a>,
    pub bank: ObserverBank,
    pub t_ibar: Vec<DMatrix<f64>>,
    pub h: Vec<&'a DMatrix<f64>>,
    pub gain: DMatrix<f64>,
    pub plant: VertexPlant,
}

/// `[ẋ; ė_1; …; ė_K]` of the runtime loop at `[x; e]` in mode `mode`: `z_k = T_k Ī x − e_k`
/// (METHOD.md §10c), `u = F x̂_h,x`, y from the vertex plant, ż from the runtime,
/// `ė_k = T_k Ī ẋ − ż_k`.
pub fn runtime_field(
    s: &Setup<'_>,
    premise: &impl PremiseMap,
    mode: usize,
    state: &DVector<f64>,
) -> DVector<f64> {
    let n = s.plant.a.nrows();
    let x = state.rows(0, n).into_owned();
    let mut off = n;
    let mut z = Vec::new();
    for ti in &s.t_ibar {
        let ne = ti.nrows();
        z.push(ti * &x - state.rows(off, ne));
        off += ne;
    }
    // x̂_h,x = z_h,x: the x rows of H are zero (checked by the certificate)
    let u = &s.gain * z[mode].rows(0, n);
    let y = &s.plant.c * &x + &s.plant.d * &u;
    let zdot = runtime_zdot(&s.bank, &s.h, premise, &z, y.as_slice(), u.as_slice());
    let xdot = &s.plant.a * &x + &s.plant.b * &u;
    let mut out = DVector::zeros(state.len());
    out.rows_mut(0, n).copy_from(&xdot);
    let mut off = n;
    for (ti, zd) in s.t_ibar.iter().zip(&zdot) {
        let ne = ti.nrows();
        out.rows_mut(off, ne).copy_from(&(ti * &xdot - zd));
        off += ne;
    }
    out
}

/// One RK4 step of `ẋ = f(x)`.
pub fn rk4(f: &dyn Fn(&DVector<f64>) -> DVector<f64>, x: &DVector<f64>, dt: f64) -> DVector<f64> {
    let k1 = f(x);
    let k2 = f(&(x + &k1 * (dt / 2.0)));
    let k3 = f(&(x + &k2 * (dt / 2.0)));
    let k4 = f(&(x + &k3 * dt));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}

/// The largest relative difference, over a trajectory of `steps` RK4 steps of `dt` from
/// `x0`, between the runtime loop and the vertex model `A(w)` of mode `mode` (plant vertex
/// `v`, gain 0, every observer at pair weights `w`); also the largest relative difference of
/// the two vector fields at the start.
pub fn compare(
    s: &Setup<'_>,
    premise: &impl PremiseMap,
    mode: usize,
    v: usize,
    w: &[PairWeights],
    x0: &DVector<f64>,
    (dt, steps): (f64, usize),
) -> (f64, f64) {
    let a = switched_mode_matrix(&s.lp, mode, v, 0, w).unwrap();
    let field0 = runtime_field(s, premise, mode, x0);
    let model0 = &a * x0;
    let field_err = (&field0 - &model0).amax() / model0.amax();
    let run = |x: &DVector<f64>| runtime_field(s, premise, mode, x);
    let lin = |x: &DVector<f64>| &a * x;
    let (mut xr, mut xl) = (x0.clone(), x0.clone());
    let mut worst = 0.0f64;
    for _ in 0..steps {
        xr = rk4(&run, &xr, dt);
        xl = rk4(&lin, &xl, dt);
        worst = worst.max((&xr - &xl).amax() / xl.amax().max(1e-300));
    }
    (field_err, worst)
}
