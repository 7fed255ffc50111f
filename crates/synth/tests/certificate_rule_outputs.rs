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

const N: usize = 3;
const S: usize = 1;
const P: usize = 3;
const R: usize = 2;

fn random(rng: &mut StdRng, rows: usize, cols: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| scale * rng.random_range(-1.0..1.0))
}

/// A three-state, two-rule plant with three uncertainty vertices, each with its own output map.
fn plant(rng: &mut StdRng, spread: f64) -> Plant {
    let a: Vec<DMatrix<f64>> = (0..R)
        .map(|_| DMatrix::identity(N, N) * -2.0 + random(rng, N, N, 0.6))
        .collect();
    let b: Vec<DMatrix<f64>> = (0..R).map(|_| random(rng, N, 1, 1.0)).collect();
    let c = DMatrix::identity(P, N) + random(rng, P, N, 0.2);
    let c_rules: Vec<DMatrix<f64>> = (0..R).map(|_| &c + random(rng, P, N, spread)).collect();
    let rules = [0, 1, 1];
    let vertices: Vec<PlantVertex> = rules
        .iter()
        .map(|&rule| PlantVertex {
            rule,
            a: &a[rule] + random(rng, N, N, 0.1),
            b: &b[rule] + random(rng, N, 1, 0.1),
        })
        .collect();
    let vertex_c = rules
        .iter()
        .map(|&rule| &c_rules[rule] + random(rng, P, N, 0.3 * spread))
        .collect();
    let df = DMatrix::from_column_slice(P, S, &[1.0, 0.3, -0.2]);
    Plant::new(a, b, c, random(rng, N, 1, 0.5), df, Some(vertices))
        .unwrap()
        .with_outputs(RuleOutputs {
            c: c_rules,
            d: vec![DMatrix::zeros(P, 1); R],
            vertex_c,
            vertex_d: vec![DMatrix::zeros(P, 1); 3],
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
        let df_pinv = (pl.df.transpose() * &pl.df).try_inverse().unwrap() * pl.df.transpose();
        let keep = DMatrix::identity(P, P) - &pl.df * &df_pinv;
        let o = pl.outputs.as_ref().unwrap();
        let c_tilde = o.c.iter().map(|cl| &pl.c + &keep * (cl - &pl.c)).collect();
        let mut g = DMatrix::zeros(N + S, P);
        g.view_mut((N, 0), (S, P)).copy_from(&df_pinv);
        let mut c_bar = DMatrix::zeros(P, N + S);
        c_bar.view_mut((0, 0), (P, N)).copy_from(&pl.c);
        c_bar.view_mut((0, N), (P, S)).copy_from(&pl.df);
        let mut e = &g * &c_bar;
        for q in 0..N {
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
        Self::new(pl, (0..R).map(|_| random(rng, N + S, P, 1.0)).collect())
    }

    fn a_tilde(pl: &Plant, j: usize) -> DMatrix<f64> {
        let mut at = DMatrix::zeros(N + S, N + S);
        at.view_mut((0, 0), (N, N)).copy_from(&pl.a[j]);
        at
    }

    fn loop_data(&self, pl: &Plant, gains: Vec<DMatrix<f64>>) -> LoopData {
        let c_bar = |c: &DMatrix<f64>| {
            let mut cb = DMatrix::zeros(P, N + S);
            cb.view_mut((0, 0), (P, N)).copy_from(c);
            cb.view_mut((0, N), (P, S)).copy_from(&pl.df);
            cb
        };
        let mut tm_pairs = Vec::new();
        for j in 0..R {
            for l in 0..R {
                tm_pairs
                    .push(&self.t * (Self::a_tilde(pl, j) - &self.kj[j] * c_bar(&self.c_tilde[l])));
            }
        }
        let mut ibar = DMatrix::zeros(N + S, N);
        ibar.view_mut((0, 0), (N, N)).fill_with_identity();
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
    d: f64,
    f: f64,
    f_dot: f64,
) -> DVector<f64> {
    let o = pl.outputs.as_ref().unwrap();
    let x = xa.rows(N + S, N).into_owned();
    let (ex, ef) = (xa.rows(0, N).into_owned(), xa[N]);
    let sum_v = |m: &dyn Fn(usize) -> DMatrix<f64>| {
        (0..mu.len()).fold(DMatrix::zeros(m(0).nrows(), m(0).ncols()), |acc, v| {
            acc + m(v) * mu[v]
        })
    };
    let cx = sum_v(&|v| o.vertex_c[v].clone());
    let fv = DVector::from_element(S, f);
    let y = &cx * &x + &pl.df * &fv;
    // f' = f + D_f⁺ Σ μ_v (C_v − C) x (§3d); e = [x − x̂_x; f' − f̂] fixes x̂, then z = x̂ − T G y
    let f_prime = &fv + &ob.df_pinv * (&cx - &pl.c) * &x;
    let mut xhat = DVector::zeros(N + S);
    xhat.rows_mut(0, N).copy_from(&(&x - &ex));
    xhat[N] = f_prime[0] - ef;
    let fhat = xhat.rows(N, S).into_owned();
    let u_in = match law {
        Law::Ftc => &y - &pl.df * &fhat,
        Law::NoFtc => y.clone(),
    };
    let u = (0..R).fold(DVector::zeros(1), |acc, k| {
        acc + &gains[k] * &u_in * mu_hat[k]
    });
    let x_dot = sum_v(&|v| pl.vertices[v].a.clone()) * &x
        + sum_v(&|v| pl.vertices[v].b.clone()) * &u
        + &pl.bd * d;
    let xhat_x = xhat.rows(0, N).into_owned();
    let yhat = (0..R).fold(&pl.df * &fhat, |acc, l| {
        acc + &ob.c_tilde[l] * &xhat_x * mu_hat[l]
    });
    let mut e_z_dot = DVector::zeros(N + S);
    for j in 0..R {
        let mut bbar = DMatrix::zeros(N + S, 1);
        bbar.view_mut((0, 0), (N, 1)).copy_from(&pl.b[j]);
        e_z_dot +=
            (Observer::a_tilde(pl, j) * &xhat + bbar * &u + &ob.kj[j] * (&y - &yhat)) * mu_hat[j];
    }
    let z_dot = &ob.t * e_z_dot;
    let y_dot = &cx * &x_dot + &pl.df * DVector::from_element(S, f_dot);
    let xhat_dot = z_dot + &ob.t * &ob.g * y_dot;
    let f_prime_dot = DVector::from_element(S, f_dot) + &ob.df_pinv * (&cx - &pl.c) * &x_dot;
    let mut xa_dot = DVector::zeros(N + S + N);
    xa_dot
        .rows_mut(0, N)
        .copy_from(&(&x_dot - xhat_dot.rows(0, N)));
    xa_dot[N] = f_prime_dot[0] - xhat_dot[N];
    xa_dot.rows_mut(N + S, N).copy_from(&x_dot);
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

/// The loop's (A, B) at fixed weights, read off the parts (the fault rate does not enter).
#[allow(clippy::too_many_arguments)]
fn loop_matrices(
    pl: &Plant,
    ob: &Observer,
    gains: &[DMatrix<f64>],
    law: Law,
    mu: &[f64],
    mu_hat: &[f64],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let na = N + S + N;
    let zero = DVector::zeros(na);
    let at = |xa: &DVector<f64>, d: f64, f: f64| {
        loop_derivative(pl, ob, gains, law, mu, mu_hat, xa, d, f, 0.0)
    };
    let a = DMatrix::from_fn(na, na, |row, col| {
        let mut xa = DVector::zeros(na);
        xa[col] = 1.0;
        at(&xa, 0.0, 0.0)[row]
    });
    let cols = if law == Law::Ftc { 1 } else { 2 };
    let b = DMatrix::from_fn(na, cols, |row, col| {
        if col == 0 {
            at(&zero, 1.0, 0.0)[row]
        } else {
            at(&zero, 0.0, 1.0)[row]
        }
    });
    (a, b)
}

#[test]
fn the_vertices_reproduce_the_loop_built_from_its_parts_for_any_weights() {
    let mut rng = StdRng::seed_from_u64(7);
    let pl = plant(&mut rng, 0.4);
    let ob = Observer::random(&pl, &mut rng);
    let gains: Vec<DMatrix<f64>> = (0..R).map(|_| random(&mut rng, 1, P, 0.8)).collect();
    let data = ob.loop_data(&pl, gains.clone());
    for law in [Law::Ftc, Law::NoFtc] {
        let vertices = closed_loop_vertices(&data, law).unwrap();
        assert_eq!(vertices.len(), 3 * R * 3 * R * R, "V × r × V × r × r");
        for _ in 0..20 {
            let mu = weights(&mut rng, 3);
            let mu_hat = weights(&mut rng, R);
            let (a, b) = loop_matrices(&pl, &ob, &gains, law, &mu, &mu_hat);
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
                "{law:?}: A differs by {:.3e}",
                (&a - &av).amax()
            );
            assert!(
                (&b - &bv).amax() < 1e-10 * scale,
                "{law:?}: B differs by {:.3e}",
                (&b - &bv).amax()
            );
            // the fault's rate enters nowhere (the descriptor form never differentiates f)
            let xa = DVector::from_fn(N + S + N, |q, _| (q as f64 * 0.7).sin());
            let with_rate =
                loop_derivative(&pl, &ob, &gains, law, &mu, &mu_hat, &xa, 0.3, 0.2, 5.0);
            let without = loop_derivative(&pl, &ob, &gains, law, &mu, &mu_hat, &xa, 0.3, 0.2, 0.0);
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
        let (mu, mu_hat) = (weights(&mut rng, 3), weights(&mut rng, R));
        let (a, _) = loop_matrices(&pl, &ob, &gains, law, &mu, &mu_hat);
        let mut av = a.clone() * 0.0;
        for v in &old {
            av += &v.a * (mu[v.i] * mu_hat[v.j] * mu_hat[v.k]);
        }
        assert!(
            (&a - &av).amax() > 1e-2,
            "{law:?}: the common-C loop should differ"
        );
    }
}

#[test]
fn a_verified_certificate_holds_for_the_loop_built_from_its_parts() {
    let mut rng = StdRng::seed_from_u64(11);
    let pl = plant(&mut rng, 0.3);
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
    let gains: Vec<DMatrix<f64>> = (0..R).map(|_| random(&mut rng, 1, P, 0.3)).collect();
    let data = ob.loop_data(&pl, gains.clone());
    for law in [Law::Ftc, Law::NoFtc] {
        let cert = certify(&data, law, None, 1e-7).unwrap();
        assert!(cert.verified, "{law:?}: {:?}", cert.lmi);
        let eta2 = cert.eta * cert.eta;
        for _ in 0..500 {
            let mu = weights(&mut rng, 3);
            let mu_hat = weights(&mut rng, R);
            let (a, b) = loop_matrices(&pl, &ob, &gains, law, &mu, &mu_hat);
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
                "{law:?}: dissipation fails ({worst:.3e}) at μ = {mu:?}, μ̂ = {mu_hat:?}"
            );
        }
    }
}

#[test]
fn rule_outputs_without_the_observers_pair_matrices_or_with_feedthrough_are_refused() {
    let mut rng = StdRng::seed_from_u64(3);
    let pl = plant(&mut rng, 0.3);
    let ob = Observer::random(&pl, &mut rng);
    let data = ob.loop_data(&pl, vec![DMatrix::zeros(1, P); R]);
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
    let many: Vec<PlantVertex> = (0..23).map(|k| pl.vertices[k % 3].clone()).collect();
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
        vertex_c: (0..23).map(|k| o.vertex_c[k % 3].clone()).collect(),
        vertex_d: vec![DMatrix::zeros(P, 1); 23],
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
