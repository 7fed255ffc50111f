//! `l2_analysis` (METHOD.md §6 bounded-real lemma; exact H∞ norm for r = 1) on the systems that
//! used to lose the L2 gain silently: lightly damped, nearly marginal and badly scaled ones.
//!
//! Every single-vertex answer is checked against two independent computations: the Hamiltonian
//! H∞ norm (`synth::hinf`) and a dense frequency sweep of σ_max(C (jωI − A)⁻¹ B) written here,
//! refined around the resonances. The LMI bound must dominate the exact norm (it is an upper
//! bound by the bounded-real lemma) and be tight (for r = 1 the lemma is exact).

use nalgebra::{Complex, DMatrix};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use synth::analysis::{l2_analysis, L2Status, BRL_MARGIN};
use synth::hinf::hinf_norm;
use tsmodel::linalg::eigenvalues;

fn random_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

/// σ_max(C (jωI − A)⁻¹ B), by complex LU and SVD — independent of `synth::hinf`.
fn gain_at(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>, w: f64) -> f64 {
    let n = a.nrows();
    let m = DMatrix::from_fn(n, n, |i, j| {
        Complex::new(-a[(i, j)], if i == j { w } else { 0.0 })
    });
    let x = m
        .lu()
        .solve(&b.map(|v| Complex::new(v, 0.0)))
        .expect("A is Hurwitz, so jωI − A is invertible");
    (c.map(|v| Complex::new(v, 0.0)) * x)
        .singular_values()
        .max()
}

/// Dense sweep: log grid over six decades around the spectrum, a fine linear grid across each
/// resonance (±200 half-bandwidths), then golden-section refinement around the best points.
fn sweep_peak(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
    let ev = eigenvalues(a).unwrap();
    let (lo, hi) = ev.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), z| {
        (lo.min(z.norm()), hi.max(z.norm()))
    });
    let mut grid = vec![0.0];
    let (l0, l1) = ((lo * 1e-3).log10(), (hi * 1e3).log10());
    for k in 0..=3000 {
        grid.push(10f64.powf(l0 + (l1 - l0) * k as f64 / 3000.0));
    }
    for z in ev.iter().filter(|z| z.im > 0.0) {
        let half = z.re.abs().max(1e-12);
        for k in -400..=400 {
            let w = z.im + half * 0.5 * k as f64;
            if w >= 0.0 {
                grid.push(w);
            }
        }
    }
    grid.sort_by(f64::total_cmp);
    let vals: Vec<f64> = grid.iter().map(|&w| gain_at(a, b, c, w)).collect();
    let mut best = vals.iter().copied().fold(0.0, f64::max);
    // Refine around every local maximum of the grid within 10 % of the best.
    for k in 0..grid.len() {
        let left = if k > 0 {
            vals[k - 1]
        } else {
            f64::NEG_INFINITY
        };
        let right = vals.get(k + 1).copied().unwrap_or(f64::NEG_INFINITY);
        if vals[k] < left || vals[k] < right || vals[k] < 0.9 * best {
            continue;
        }
        let (mut x0, mut x1) = (grid[k.saturating_sub(1)], grid[(k + 1).min(grid.len() - 1)]);
        let phi = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..80 {
            let (p, q) = (x1 - phi * (x1 - x0), x0 + phi * (x1 - x0));
            if gain_at(a, b, c, p) > gain_at(a, b, c, q) {
                x1 = q;
            } else {
                x0 = p;
            }
        }
        best = best.max(gain_at(a, b, c, 0.5 * (x0 + x1)));
    }
    best
}

/// A random well-conditioned similarity V (a perturbed identity times a random rotation-like
/// factor), so that the spectrum we build is the spectrum of A.
fn similarity(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    DMatrix::identity(n, n) + random_matrix(rng, n, n) * 0.4
}

/// n = 7: three lightly damped pairs (ζ ~ 0.005–0.05) and one real pole, as in issue 11
/// (poles like −0.0125 ± 0.52i, H∞ ~ 10²).
fn lightly_damped(rng: &mut StdRng) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let n = 7;
    let mut j = DMatrix::zeros(n, n);
    for k in 0..3 {
        let w = rng.random_range(0.2..3.0);
        let sigma = -w * rng.random_range(0.005..0.05);
        j[(2 * k, 2 * k)] = sigma;
        j[(2 * k + 1, 2 * k + 1)] = sigma;
        j[(2 * k, 2 * k + 1)] = w;
        j[(2 * k + 1, 2 * k)] = -w;
    }
    j[(6, 6)] = -rng.random_range(0.1..2.0);
    let v = similarity(rng, n);
    let a = &v * j * v.clone().try_inverse().unwrap();
    (a, random_matrix(rng, n, 1), random_matrix(rng, 3, n))
}

/// Poles within 1e-3 of the imaginary axis (ζ down to 5e-4): peaks of 10³–10⁴.
fn nearly_marginal(rng: &mut StdRng) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let n = 4;
    let mut j = DMatrix::zeros(n, n);
    for k in 0..2 {
        let w = rng.random_range(0.5..2.0);
        let sigma = -rng.random_range(1e-3..5e-3);
        j[(2 * k, 2 * k)] = sigma;
        j[(2 * k + 1, 2 * k + 1)] = sigma;
        j[(2 * k, 2 * k + 1)] = w;
        j[(2 * k + 1, 2 * k)] = -w;
    }
    let v = similarity(rng, n);
    let a = &v * j * v.clone().try_inverse().unwrap();
    (a, random_matrix(rng, n, 2), random_matrix(rng, 2, n))
}

/// A lightly damped or generic stable system in coordinates scaled by S = diag(10^u),
/// u ∈ [−3, 3] (entries of A spanning 1e-3…1e3 relative), and B, C scaled by 10^±2.
fn badly_scaled(rng: &mut StdRng) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (a, b, c) = if rng.random_bool(0.5) {
        lightly_damped(rng)
    } else {
        generic(rng)
    };
    let n = a.nrows();
    let s: Vec<f64> = (0..n)
        .map(|_| 10f64.powf(rng.random_range(-1.5..1.5)))
        .collect();
    let sd = DMatrix::from_fn(n, n, |i, j| if i == j { s[i] } else { 0.0 });
    let si = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 / s[i] } else { 0.0 });
    let (kb, kc) = (
        10f64.powf(rng.random_range(-2.0..2.0)),
        10f64.powf(rng.random_range(-2.0..2.0)),
    );
    (&si * a * &sd, &si * b * kb, c * &sd * kc)
}

/// Generic random stable system, n = 2…8, stability margin 0.01…1.
fn generic(rng: &mut StdRng) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let n = rng.random_range(2..=8);
    let g = random_matrix(rng, n, n) * 2.0;
    let abscissa = tsmodel::linalg::spectral_abscissa(&g).unwrap();
    let a = g - DMatrix::identity(n, n) * (abscissa + rng.random_range(0.01..1.0));
    let (m, p) = (rng.random_range(1..=3), rng.random_range(1..=3));
    (a, random_matrix(rng, n, m), random_matrix(rng, p, n))
}

fn entry_span(m: &DMatrix<f64>) -> f64 {
    let nz: Vec<f64> = m.iter().map(|v| v.abs()).filter(|v| *v > 0.0).collect();
    nz.iter().copied().fold(0.0, f64::max) / nz.iter().copied().fold(f64::INFINITY, f64::min)
}

#[test]
fn every_stable_single_vertex_system_gets_a_verified_exact_l2_gain() {
    type Gen = fn(&mut StdRng) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);
    let kinds: [(&str, Gen, usize); 4] = [
        ("lightly damped", lightly_damped, 60),
        ("nearly marginal", nearly_marginal, 40),
        ("badly scaled", badly_scaled, 60),
        ("generic", generic, 40),
    ];
    let mut rng = StdRng::seed_from_u64(11);
    let mut widest_span = 0.0f64;
    let mut largest_norm = 0.0f64;
    let mut tested = 0;
    for (kind, make, count) in kinds {
        for case in 0..count {
            let (a, b, c) = make(&mut rng);
            if kind == "badly scaled" {
                widest_span = widest_span.max(entry_span(&a));
            }
            let exact = hinf_norm(&a, &b, &c, 1e-10).unwrap().gamma;
            largest_norm = largest_norm.max(exact);
            let r = l2_analysis(std::slice::from_ref(&a), Some(&b), &c).unwrap();
            let ctx = format!("{kind} #{case}: A = {a:.4e}, status {}", r.status);
            assert_eq!(r.status, L2Status::Verified, "{ctx}");
            let gamma = r.gamma.expect("a verified gain");
            assert!(gamma.is_finite(), "{ctx}");
            assert!(
                (gamma - exact).abs() <= 1e-6 * exact,
                "{ctx}: gain {gamma} vs Hamiltonian {exact}"
            );
            let bound = r.lmi_bound.expect("the LMI bound beside it");
            assert!(
                bound >= exact * (1.0 - 1e-6),
                "{ctx}: LMI bound {bound} below the exact norm {exact}"
            );
            // Tight up to the margin: with M ⪯ −ε' I (ε ≤ ε' ≤ 2ε, see synth::scaling) the
            // optimum is γ² = ε' + ‖[C; √ε' I](sI − A)⁻¹B‖∞² (bounded-real lemma for the
            // augmented output), the re-centring may give up 1e-4 of γ², and a back-off of a
            // degenerate optimum the δ it reports (`lmi::Problem::solve_backed_off`).
            let eps2 = 2.0 * BRL_MARGIN;
            let mut c_aug = DMatrix::zeros(c.nrows() + a.nrows(), a.nrows());
            c_aug.view_mut((0, 0), c.shape()).copy_from(&c);
            c_aug
                .view_mut((c.nrows(), 0), a.shape())
                .copy_from(&(DMatrix::identity(a.nrows(), a.nrows()) * eps2.sqrt()));
            let aug = hinf_norm(&a, &b, &c_aug, 1e-10).unwrap().gamma;
            let lmi = r.lmi.as_ref().unwrap();
            let back_off = lmi.back_off.unwrap_or(0.0);
            assert!(
                bound * bound <= (eps2 + aug * aug) * (1.0 + 2e-4) * (1.0 + back_off),
                "{ctx}: LMI bound {bound} not tight (exact {exact}, with the margin {aug}, \
                 back-off {back_off})"
            );
            assert!(lmi.verified && lmi.worst_eigenvalue.unwrap() < 0.0, "{ctx}");
            let sweep = sweep_peak(&a, &b, &c);
            assert!(
                sweep <= exact * (1.0 + 1e-9) && sweep >= exact * (1.0 - 1e-6),
                "{ctx}: sweep {sweep} vs Hamiltonian {exact}"
            );
            tested += 1;
        }
    }
    assert_eq!(tested, 200);
    // The generators did produce what they claim.
    assert!(
        widest_span > 1e4,
        "badly scaled entries span only {widest_span:.1e}"
    );
    assert!(largest_norm > 1e3, "largest norm only {largest_norm:.1e}");
}

#[test]
fn issue_11_example_lightly_damped_n7_has_its_gain() {
    // Poles −0.0125 ± 0.52i (ζ = 0.024) among others, one input, three outputs.
    let mut rng = StdRng::seed_from_u64(137);
    let (_, b, c) = lightly_damped(&mut rng);
    let mut j = DMatrix::zeros(7, 7);
    for (k, (s, w)) in [(-0.0125, 0.52), (-0.05, 1.3), (-0.02, 2.1)]
        .into_iter()
        .enumerate()
    {
        j[(2 * k, 2 * k)] = s;
        j[(2 * k + 1, 2 * k + 1)] = s;
        j[(2 * k, 2 * k + 1)] = w;
        j[(2 * k + 1, 2 * k)] = -w;
    }
    j[(6, 6)] = -0.7;
    let v = similarity(&mut rng, 7);
    let a = &v * j * v.clone().try_inverse().unwrap();
    let r = l2_analysis(std::slice::from_ref(&a), Some(&b), &c).unwrap();
    assert_eq!(r.status, L2Status::Verified, "{}", r.status);
    let sweep = sweep_peak(&a, &b, &c);
    assert!((r.gamma.unwrap() - sweep).abs() <= 1e-6 * sweep);
    // The JSON a caller prints: status as a string, P as rows.
    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(v["status"], "verified");
    assert_eq!(v["p"].as_array().unwrap().len(), 7);
    assert!(v["gamma"].as_f64().unwrap() > 10.0 && v["lmi_bound"].as_f64().is_some());
}

#[test]
fn two_lightly_damped_vertices_get_a_verified_common_bound_above_each_vertex_norm() {
    let mut rng = StdRng::seed_from_u64(5);
    let mut checked = 0;
    for _ in 0..10 {
        let (a1, b, c) = lightly_damped(&mut rng);
        // A second vertex shifted by −0.002 I: any P with He(P A1) ≺ 0 also has
        // He(P A2) = He(P A1) − 0.004 P ≺ 0, so the pair is quadratically stable.
        let a2 = &a1 - DMatrix::identity(7, 7) * 0.002;
        let r = l2_analysis(&[a1.clone(), a2.clone()], Some(&b), &c).unwrap();
        match &r.status {
            L2Status::Verified => {
                let bound = r.gamma.unwrap();
                assert_eq!(r.lmi_bound, Some(bound));
                for (a, h) in [&a1, &a2].into_iter().zip(&r.vertex_hinf) {
                    let exact = hinf_norm(a, &b, &c, 1e-10).unwrap().gamma;
                    assert!((h - exact).abs() <= 1e-9 * exact);
                    assert!(bound >= exact * (1.0 - 1e-6), "{bound} < {exact}");
                }
                checked += 1;
            }
            other => panic!("two stable vertices A and A − 0.002 I: {other}"),
        }
    }
    assert_eq!(checked, 10);
}

#[test]
fn statuses_say_why_there_is_no_gain() {
    let stable = DMatrix::from_row_slice(2, 2, &[-1.0, 0.5, -0.5, -2.0]);
    let unstable = DMatrix::from_row_slice(2, 2, &[0.1, 1.0, 0.0, -1.0]);
    let bd = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let cz = DMatrix::identity(2, 2);
    let r = l2_analysis(std::slice::from_ref(&stable), None, &cz).unwrap();
    assert_eq!(r.status, L2Status::NoDisturbanceInput);
    assert!(r.gamma.is_none() && r.lmi.is_none());
    let r = l2_analysis(&[stable.clone(), unstable], Some(&bd), &cz).unwrap();
    assert_eq!(r.status, L2Status::NotQuadraticallyStable);
    assert!(r.gamma.is_none());
    // Two Hurwitz vertices without a common quadratic Lyapunov function (the paper's printed
    // S_1, S_2 blocks; Shorten–Narendra, see analysis_crosschecks.rs).
    let a1 = DMatrix::from_row_slice(2, 2, &[-6.9425, -0.8758, 26.8958, -7.7952]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-0.4751, -0.9968, 0.6997, -0.4918]);
    let r = l2_analysis(&[a1, a2], Some(&bd), &cz).unwrap();
    assert_eq!(r.status, L2Status::NotQuadraticallyStable);
    assert_eq!(
        r.vertex_hinf.len(),
        2,
        "the vertex norms are still reported"
    );
    assert!(r.gamma.is_none() && r.lmi_bound.is_none());
}

#[test]
fn status_serialises_in_kebab_case_with_the_reason() {
    let s = |v: &L2Status| serde_json::to_value(v).unwrap();
    assert_eq!(s(&L2Status::Verified), "verified");
    assert_eq!(
        s(&L2Status::NotQuadraticallyStable),
        "not-quadratically-stable"
    );
    assert_eq!(s(&L2Status::NoDisturbanceInput), "no-disturbance-input");
    let u = L2Status::Unverified {
        status: lmi::Status::AlmostSolved,
        worst_eigenvalue: Some(3e-9),
        first_failure: Some("bounded-real LMI (vertex 1, original coordinates)".into()),
    };
    let v = s(&u);
    assert_eq!(v["unverified"]["status"], "AlmostSolved");
    assert_eq!(v["unverified"]["worst_eigenvalue"], 3e-9);
    let back: L2Status = serde_json::from_value(v).unwrap();
    assert_eq!(back, u);
    assert!(u.to_string().contains("almost solved") && u.to_string().contains("3.000e-9"));
}
