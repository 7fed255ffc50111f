//! The §6 certificate with rule-dependent outputs (METHOD.md §3d, §6b) checked against the loop
//! built from its parts, not from the certificate's algebra: the plant y = Σ_v μ_v C_v x + D_f f,
//! the §3d observer in its x̂-form (E ż = Σ_j μ̂_j [Ã_j x̂ + B̄_j u + K_j (y − ŷ)], x̂ = z + T G y)
//! and the law u = Σ_k μ̂_k K_k (y − D_f f̂) (or K_k y). At fixed weights the loop is linear in
//! x_a = [e; x] and the inputs, so its matrices are read off column by column and must equal the
//! vertex matrices of `closed_loop_vertices` weighted by μ_i μ_v' μ̂_j μ̂_l μ̂_k.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use synth::certificate::{
    certify, closed_loop_vertices, Law, LoopData, LoopOutputs, OutputIndices,
};
use synth::descriptor::{Plant, PlantVertex, RuleOutputs};

const R: usize = 2;
/// Plant vertices (rules 0, 1, 1).
const V: usize = 3;

/// The loop's dimensions: states, faults, outputs, inputs, disturbances. Every test runs on one
/// input, fault and disturbance and again on two of each, so a transposed or misplaced block
/// cannot hide behind a 1 × 1 one.
#[derive(Clone, Copy, Debug)]
struct Dims {
    n: usize,
    s: usize,
    p: usize,
    m: usize,
    nd: usize,
}

const DIMS: [Dims; 2] = [
    Dims {
        n: 3,
        s: 1,
        p: 3,
        m: 1,
        nd: 1,
    },
    Dims {
        n: 3,
        s: 2,
        p: 4,
        m: 2,
        nd: 2,
    },
];

impl Dims {
    fn of(pl: &Plant) -> Self {
        Dims {
            n: pl.n(),
            s: pl.s(),
            p: pl.c.nrows(),
            m: pl.b[0].ncols(),
            nd: pl.nd(),
        }
    }
}

fn random(rng: &mut StdRng, rows: usize, cols: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| scale * rng.random_range(-1.0..1.0))
}

/// A two-rule plant of dimensions `dm` with three uncertainty vertices, each with its own
/// output map; the faults act on the first s sensors (D_f of full column rank).
fn plant(rng: &mut StdRng, spread: f64, dm: Dims) -> Plant {
    let Dims { n, s, p, m, nd } = dm;
    let a: Vec<DMatrix<f64>> = (0..R)
        .map(|_| DMatrix::identity(n, n) * -2.0 + random(rng, n, n, 0.6))
        .collect();
    let b: Vec<DMatrix<f64>> = (0..R).map(|_| random(rng, n, m, 1.0)).collect();
    let c = DMatrix::identity(p, n) + random(rng, p, n, 0.2);
    let c_rules: Vec<DMatrix<f64>> = (0..R).map(|_| &c + random(rng, p, n, spread)).collect();
    let rules = [0, 1, 1];
    let vertices: Vec<PlantVertex> = rules
        .iter()
        .map(|&rule| PlantVertex {
            rule,
            a: &a[rule] + random(rng, n, n, 0.1),
            b: &b[rule] + random(rng, n, m, 0.1),
        })
        .collect();
    let vertex_c = rules
        .iter()
        .map(|&rule| &c_rules[rule] + random(rng, p, n, 0.3 * spread))
        .collect();
    let df = DMatrix::identity(p, s) + random(rng, p, s, 0.3);
    Plant::new(a, b, c, random(rng, n, nd, 0.5), df, Some(vertices))
        .unwrap()
        .with_outputs(RuleOutputs {
            c: c_rules,
            d: vec![DMatrix::zeros(p, m); R],
            vertex_c,
            vertex_d: vec![DMatrix::zeros(p, m); V],
        })
        .unwrap()
}

/// The §3b/§3d observer's fixed matrices for injection gains `kj`: E, T, G, C̃_l, M_jl.
struct Observer {
    e: DMatrix<f64>,
    t: DMatrix<f64>,
    g: DMatrix<f64>,
    kj: Vec<DMatrix<f64>>,
    c_tilde: Vec<DMatrix<f64>>,
    df_pinv: DMatrix<f64>,
}

impl Observer {
    fn new(pl: &Plant, kj: Vec<DMatrix<f64>>) -> Self {
        let Dims { n, s, p, .. } = Dims::of(pl);
        let df_pinv = (pl.df.transpose() * &pl.df).try_inverse().unwrap() * pl.df.transpose();
        let keep = DMatrix::identity(p, p) - &pl.df * &df_pinv;
        let o = pl.outputs.as_ref().unwrap();
        let c_tilde = o.c.iter().map(|cl| &pl.c + &keep * (cl - &pl.c)).collect();
        let mut g = DMatrix::zeros(n + s, p);
        g.view_mut((n, 0), (s, p)).copy_from(&df_pinv);
        let mut c_bar = DMatrix::zeros(p, n + s);
        c_bar.view_mut((0, 0), (p, n)).copy_from(&pl.c);
        c_bar.view_mut((0, n), (p, s)).copy_from(&pl.df);
        let mut e = &g * &c_bar;
        for q in 0..n {
            e[(q, q)] += 1.0;
        }
        let t = e.clone().try_inverse().unwrap();
        Observer {
            e,
            t,
            g,
            kj,
            c_tilde,
            df_pinv,
        }
    }

    /// With random injection gains K_j (the loop's algebra holds for any).
    fn random(pl: &Plant, rng: &mut StdRng) -> Self {
        let Dims { n, s, p, .. } = Dims::of(pl);
        Self::new(pl, (0..R).map(|_| random(rng, n + s, p, 1.0)).collect())
    }

    fn a_tilde(pl: &Plant, j: usize) -> DMatrix<f64> {
        let Dims { n, s, .. } = Dims::of(pl);
        let mut at = DMatrix::zeros(n + s, n + s);
        at.view_mut((0, 0), (n, n)).copy_from(&pl.a[j]);
        at
    }

    fn loop_data(&self, pl: &Plant, gains: Vec<DMatrix<f64>>) -> LoopData {
        let Dims { n, s, p, .. } = Dims::of(pl);
        let c_bar = |c: &DMatrix<f64>| {
            let mut cb = DMatrix::zeros(p, n + s);
            cb.view_mut((0, 0), (p, n)).copy_from(c);
            cb.view_mut((0, n), (p, s)).copy_from(&pl.df);
            cb
        };
        let mut tm_pairs = Vec::new();
        for j in 0..R {
            for l in 0..R {
                tm_pairs
                    .push(&self.t * (Self::a_tilde(pl, j) - &self.kj[j] * c_bar(&self.c_tilde[l])));
            }
        }
        let mut ibar = DMatrix::zeros(n + s, n);
        ibar.view_mut((0, 0), (n, n)).fill_with_identity();
        LoopData {
            plant: pl.clone(),
            tm: (0..R)
                .map(|j| &self.t * (Self::a_tilde(pl, j) - &self.kj[j] * c_bar(&pl.c)))
                .collect(),
            t_ibar: &self.t * ibar,
            k: gains,
            premise_measured: false,
            rule_outputs: Some(LoopOutputs {
                tm_pairs,
                tk: self.kj.iter().map(|k| &self.t * k).collect(),
                c_rule: self.c_tilde.clone(),
            }),
        }
    }
}

/// Derivative of x_a = [e; x] of the loop built from its parts, at plant vertex weights `mu`
/// and estimated rule weights `mu_hat`, for the state `xa`, disturbance `d` and fault `f`
/// (with its rate `f_dot`).
#[allow(clippy::too_many_arguments)]
fn loop_derivative(
    pl: &Plant,
    ob: &Observer,
    gains: &[DMatrix<f64>],
    law: Law,
    mu: &[f64],
    mu_hat: &[f64],
    xa: &DVector<f64>,
    d: &DVector<f64>,
    f: &DVector<f64>,
    f_dot: &DVector<f64>,
) -> DVector<f64> {
    let Dims { n, s, m, .. } = Dims::of(pl);
    let o = pl.outputs.as_ref().unwrap();
    let x = xa.rows(n + s, n).into_owned();
    let (ex, ef) = (xa.rows(0, n).into_owned(), xa.rows(n, s).into_owned());
    let sum_v = |mat: &dyn Fn(usize) -> DMatrix<f64>| {
        (0..mu.len()).fold(DMatrix::zeros(mat(0).nrows(), mat(0).ncols()), |acc, v| {
            acc + mat(v) * mu[v]
        })
    };
    let cx = sum_v(&|v| o.vertex_c[v].clone());
    let y = &cx * &x + &pl.df * f;
    // f' = f + D_f⁺ Σ μ_v (C_v − C) x (§3d); e = [x − x̂_x; f' − f̂] fixes x̂, then z = x̂ − T G y
    let f_prime = f + &ob.df_pinv * (&cx - &pl.c) * &x;
    let mut xhat = DVector::zeros(n + s);
    xhat.rows_mut(0, n).copy_from(&(&x - &ex));
    xhat.rows_mut(n, s).copy_from(&(&f_prime - &ef));
    let fhat = xhat.rows(n, s).into_owned();
    let u_in = match law {
        Law::Ftc => &y - &pl.df * &fhat,
        Law::NoFtc => y.clone(),
    };
    let u = (0..R).fold(DVector::zeros(m), |acc, k| {
        acc + &gains[k] * &u_in * mu_hat[k]
    });
    let x_dot = sum_v(&|v| pl.vertices[v].a.clone()) * &x
        + sum_v(&|v| pl.vertices[v].b.clone()) * &u
        + &pl.bd * d;
    let xhat_x = xhat.rows(0, n).into_owned();
    let yhat = (0..R).fold(&pl.df * &fhat, |acc, l| {
        acc + &ob.c_tilde[l] * &xhat_x * mu_hat[l]
    });
    let mut e_z_dot = DVector::zeros(n + s);
    for j in 0..R {
        let mut bbar = DMatrix::zeros(n + s, m);
        bbar.view_mut((0, 0), (n, m)).copy_from(&pl.b[j]);
        e_z_dot +=
            (Observer::a_tilde(pl, j) * &xhat + bbar * &u + &ob.kj[j] * (&y - &yhat)) * mu_hat[j];
    }
    let z_dot = &ob.t * e_z_dot;
    let y_dot = &cx * &x_dot + &pl.df * f_dot;
    let xhat_dot = z_dot + &ob.t * &ob.g * y_dot;
    let f_prime_dot = f_dot + &ob.df_pinv * (&cx - &pl.c) * &x_dot;
    let mut xa_dot = DVector::zeros(n + s + n);
    xa_dot
        .rows_mut(0, n)
        .copy_from(&(&x_dot - xhat_dot.rows(0, n)));
    xa_dot
        .rows_mut(n, s)
        .copy_from(&(&f_prime_dot - xhat_dot.rows(n, s)));
    xa_dot.rows_mut(n + s, n).copy_from(&x_dot);
    // unused: ob.e (the identity E ė = Ī ẋ − E ż is not assumed here)
    let _ = &ob.e;
    xa_dot
}

fn weights(rng: &mut StdRng, k: usize) -> Vec<f64> {
    let w: Vec<f64> = (0..k)
        .map(|_| rng.random_range(0.0..1.0f64).powi(2))
        .collect();
    let total: f64 = w.iter().sum();
    w.iter().map(|x| x / total).collect()
}

/// The loop's (A, B) at fixed weights, read off the parts column by column; B's columns are
/// the disturbances, then (no FTC) the faults, as the certificate orders them (the fault rate
/// does not enter).
fn loop_matrices(
    pl: &Plant,
    ob: &Observer,
    gains: &[DMatrix<f64>],
    law: Law,
    (mu, mu_hat): (&[f64], &[f64]),
) -> (DMatrix<f64>, DMatrix<f64>) {
    let Dims { n, s, nd, .. } = Dims::of(pl);
    let na = n + s + n;
    let unit = |len: usize, q: Option<usize>| {
        DVector::from_fn(len, |r, _| if Some(r) == q { 1.0 } else { 0.0 })
    };
    let at = |xa: &DVector<f64>, d: &DVector<f64>, f: &DVector<f64>| {
        loop_derivative(pl, ob, gains, law, mu, mu_hat, xa, d, f, &unit(s, None))
    };
    let a = DMatrix::from_fn(na, na, |row, col| {
        at(&unit(na, Some(col)), &unit(nd, None), &unit(s, None))[row]
    });
    let cols = if law == Law::Ftc { nd } else { nd + s };
    let b = DMatrix::from_fn(na, cols, |row, col| {
        let (d, f) = if col < nd {
            (unit(nd, Some(col)), unit(s, None))
        } else {
            (unit(nd, None), unit(s, Some(col - nd)))
        };
        at(&unit(na, None), &d, &f)[row]
    });
    (a, b)
}

#[test]
fn the_vertices_reproduce_the_loop_built_from_its_parts_for_any_weights() {
    for dm in DIMS {
        let mut rng = StdRng::seed_from_u64(7);
        let pl = plant(&mut rng, 0.4, dm);
        let ob = Observer::random(&pl, &mut rng);
        let gains: Vec<DMatrix<f64>> = (0..R).map(|_| random(&mut rng, dm.m, dm.p, 0.8)).collect();
        let data = ob.loop_data(&pl, gains.clone());
        for law in [Law::Ftc, Law::NoFtc] {
            let vertices = closed_loop_vertices(&data, law).unwrap();
            assert_eq!(vertices.len(), V * R * V * R * R, "V × r × V × r × r");
            for _ in 0..20 {
                let mu = weights(&mut rng, V);
                let mu_hat = weights(&mut rng, R);
                let (a, b) = loop_matrices(&pl, &ob, &gains, law, (&mu, &mu_hat));
                let (mut av, mut bv) = (a.clone() * 0.0, b.clone() * 0.0);
                for v in &vertices {
                    let o: OutputIndices = v.outputs.unwrap();
                    let w = mu[v.i] * mu[o.vertex] * mu_hat[v.j] * mu_hat[o.rule] * mu_hat[v.k];
                    av += &v.a * w;
                    bv += &v.b * w;
                }
                let scale = a.amax().max(1.0);
                assert!(
                    (&a - &av).amax() < 1e-10 * scale,
                    "{dm:?} {law:?}: A differs by {:.3e}",
                    (&a - &av).amax()
                );
                assert!(
                    (&b - &bv).amax() < 1e-10 * scale,
                    "{dm:?} {law:?}: B differs by {:.3e}",
                    (&b - &bv).amax()
                );
                // the fault's rate enters nowhere (the descriptor form never differentiates f)
                let xa = DVector::from_fn(dm.n + dm.s + dm.n, |q, _| (q as f64 * 0.7).sin());
                let d = DVector::from_fn(dm.nd, |q, _| 0.3 - 0.1 * q as f64);
                let f = DVector::from_fn(dm.s, |q, _| 0.2 + 0.1 * q as f64);
                let rate = DVector::from_element(dm.s, 5.0);
                let with_rate =
                    loop_derivative(&pl, &ob, &gains, law, &mu, &mu_hat, &xa, &d, &f, &rate);
                let without = loop_derivative(
                    &pl,
                    &ob,
                    &gains,
                    law,
                    &mu,
                    &mu_hat,
                    &xa,
                    &d,
                    &f,
                    &(rate * 0.0),
                );
                assert!((with_rate - without).amax() < 1e-10);
            }
            // power: the common-C vertices (the certificate before §6b) miss the output mismatch
            let common = LoopData {
                plant: Plant::new(
                    pl.a.clone(),
                    pl.b.clone(),
                    pl.c.clone(),
                    pl.bd.clone(),
                    pl.df.clone(),
                    Some(pl.vertices.clone()),
                )
                .unwrap(),
                rule_outputs: None,
                ..data.clone()
            };
            let old = closed_loop_vertices(&common, law).unwrap();
            let (mu, mu_hat) = (weights(&mut rng, V), weights(&mut rng, R));
            let (a, _) = loop_matrices(&pl, &ob, &gains, law, (&mu, &mu_hat));
            let mut av = a.clone() * 0.0;
            for v in &old {
                av += &v.a * (mu[v.i] * mu_hat[v.j] * mu_hat[v.k]);
            }
            assert!(
                (&a - &av).amax() > 1e-2,
                "{dm:?} {law:?}: the common-C loop should differ"
            );
        }
    }
}

#[test]
fn a_verified_certificate_holds_for_the_loop_built_from_its_parts() {
    for dm in DIMS {
        let mut rng = StdRng::seed_from_u64(11);
        let pl = plant(&mut rng, 0.3, dm);
        // a §3d observer designed by the toolkit (perturbation variant, injection structure)
        let obs = synth::observer::design_observer(
            &pl,
            &synth::observer::ObserverOptions {
                structure: synth::observer::ObserverStructure::Injection,
                ..Default::default()
            },
        )
        .unwrap();
        let ob = Observer::new(&pl, obs.k.clone());
        let gains: Vec<DMatrix<f64>> = (0..R).map(|_| random(&mut rng, dm.m, dm.p, 0.3)).collect();
        let data = ob.loop_data(&pl, gains.clone());
        for law in [Law::Ftc, Law::NoFtc] {
            let cert = certify(&data, law, None, 1e-7).unwrap();
            assert!(cert.verified, "{dm:?} {law:?}: {:?}", cert.lmi);
            let eta2 = cert.eta * cert.eta;
            for _ in 0..500 {
                let mu = weights(&mut rng, V);
                let mu_hat = weights(&mut rng, R);
                let (a, b) = loop_matrices(&pl, &ob, &gains, law, (&mu, &mu_hat));
                let na = a.nrows();
                let nb = b.ncols();
                let pa = &cert.p * &a;
                let mut m = DMatrix::zeros(na + nb, na + nb);
                m.view_mut((0, 0), (na, na))
                    .copy_from(&(&pa + pa.transpose() + DMatrix::identity(na, na)));
                let pb = &cert.p * &b;
                m.view_mut((0, na), (na, nb)).copy_from(&pb);
                m.view_mut((na, 0), (nb, na)).copy_from(&pb.transpose());
                m.view_mut((na, na), (nb, nb))
                    .copy_from(&(DMatrix::identity(nb, nb) * -eta2));
                let worst = SymmetricEigen::new(m).eigenvalues.max();
                assert!(
                    worst < 0.0,
                    "{dm:?} {law:?}: dissipation fails ({worst:.3e}) at μ = {mu:?}, μ̂ = {mu_hat:?}"
                );
            }
        }
    }
}

#[test]
fn rule_outputs_without_the_observers_pair_matrices_or_with_feedthrough_are_refused() {
    let mut rng = StdRng::seed_from_u64(3);
    let dm = DIMS[0];
    let pl = plant(&mut rng, 0.3, dm);
    let ob = Observer::random(&pl, &mut rng);
    let data = ob.loop_data(&pl, vec![DMatrix::zeros(dm.m, dm.p); R]);
    let missing = LoopData {
        rule_outputs: None,
        ..data.clone()
    };
    let e = closed_loop_vertices(&missing, Law::Ftc)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("rule-dependent outputs") && e.contains("rule_outputs"),
        "{e}"
    );
    let mut o = pl.outputs.clone().unwrap();
    o.vertex_d[1][(2, 0)] = 0.5;
    let fed = LoopData {
        plant: pl.clone().with_outputs(o).unwrap(),
        ..data.clone()
    };
    let e = closed_loop_vertices(&fed, Law::NoFtc)
        .unwrap_err()
        .to_string();
    assert!(e.contains("feedthrough") && e.contains("vertex D_v"), "{e}");
    // more vertices than a certificate may hold are refused before any is built:
    // 23² plant vertices × 2² observer rules × 2 gains = 4232 > 4096
    let many: Vec<PlantVertex> = (0..23).map(|k| pl.vertices[k % V].clone()).collect();
    let o = pl.outputs.clone().unwrap();
    let big = Plant::new(
        pl.a.clone(),
        pl.b.clone(),
        pl.c.clone(),
        pl.bd.clone(),
        pl.df.clone(),
        Some(many),
    )
    .unwrap()
    .with_outputs(RuleOutputs {
        vertex_c: (0..23).map(|k| o.vertex_c[k % V].clone()).collect(),
        vertex_d: vec![DMatrix::zeros(dm.p, dm.m); 23],
        ..o
    })
    .unwrap();
    let e = closed_loop_vertices(
        &LoopData {
            plant: big,
            ..data.clone()
        },
        Law::Ftc,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("4232 closed-loop vertices"), "{e}");
    let mut short = data.clone();
    short.rule_outputs.as_mut().unwrap().tm_pairs.pop();
    let e = closed_loop_vertices(&short, Law::Ftc)
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 pair matrices"), "{e}");
}
