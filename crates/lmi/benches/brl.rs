//! Benchmark: the 16×16 bounded-real LMI (n = 6, 5 inputs, 5 outputs) and ten such LMIs
//! sharing γ. Prints JSON with medians of model-building time (expression construction +
//! compilation to Clarabel form) and Clarabel's solve time. Run: `cargo bench -p lmi`.

use lmi::{Expr, Problem};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

fn random_stable(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let g = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let shift = g
        .clone()
        .complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::MIN, f64::max)
        + 0.5;
    g - DMatrix::identity(n, n) * shift
}

/// [[He(P A), P B, Cᵀ], [*, −γ I, 0], [*, *, −γ I]] ≺ 0 for each system, P_k ≻ 0, min γ.
fn build(systems: &[(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)]) -> Problem {
    let mut p = Problem::new();
    let gamma = p.scalar("γ");
    for (k, (a, b, c)) in systems.iter().enumerate() {
        let pk = p.symmetric(&format!("P{k}"), a.nrows());
        let pe = pk.expr();
        let he = pe.rmul(a).unwrap().he().unwrap();
        let pb = pe.rmul(b).unwrap();
        let ct = Expr::constant(&c.transpose());
        let gi = gamma
            .expr()
            .kron_left(&DMatrix::identity(b.ncols(), b.ncols()))
            .neg();
        let go = gamma
            .expr()
            .kron_left(&DMatrix::identity(c.nrows(), c.nrows()))
            .neg();
        let zero = Expr::zeros(c.nrows(), b.ncols());
        let m = Expr::sym_block(&[
            vec![Some(&he)],
            vec![Some(&pb.t()), Some(&gi)],
            vec![Some(&ct.t()), Some(&zero), Some(&go)],
        ])
        .unwrap();
        p.negative_definite(&format!("BRL {k}"), m, 1e-8).unwrap();
        p.positive_definite(&format!("P{k} ≻ 0"), pe, 1e-8).unwrap();
    }
    p.minimize(gamma.expr()).unwrap();
    p.settings.tol_feas = 1e-10;
    p.settings.tol_gap_abs = 1e-10;
    p.settings.tol_gap_rel = 1e-10;
    p
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench(name: &str, count: usize, repeats: usize) -> String {
    let mut rng = StdRng::seed_from_u64(6);
    let systems: Vec<_> = (0..count)
        .map(|_| {
            let a = random_stable(&mut rng, 6);
            let b = DMatrix::from_fn(6, 5, |_, _| rng.random_range(-1.0..1.0));
            let c = DMatrix::from_fn(5, 6, |_, _| rng.random_range(-1.0..1.0));
            (a, b, c)
        })
        .collect();
    let (mut build_s, mut solve_s, mut iters, mut gamma) = (Vec::new(), Vec::new(), 0, 0.0);
    for _ in 0..repeats {
        let t0 = Instant::now();
        let p = build(&systems);
        let expr_s = t0.elapsed().as_secs_f64();
        let sol = p.solve().unwrap();
        assert!(sol.verified(), "{name}: not verified");
        build_s.push(expr_s + sol.build_seconds);
        solve_s.push(sol.solve_seconds);
        iters = sol.iterations;
        gamma = sol.objective.unwrap();
    }
    let (b, s) = (median(build_s), median(solve_s));
    format!(
        "  \"{name}\": {{\"lmis\": {count}, \"lmi_size\": 16, \"build_s\": {b:.3e}, \"solve_s\": {s:.3e}, \"build_fraction\": {:.4}, \"iterations\": {iters}, \"gamma\": {gamma:.6}}}",
        b / s
    )
}

fn main() {
    // `cargo test --benches` passes --bench-less flags; run quickly there.
    let quick = std::env::args().any(|a| a == "--test");
    let repeats = if quick { 1 } else { 21 };
    let rows = [
        bench("brl_single", 1, repeats),
        bench("brl_ten_shared_gamma", 10, repeats),
    ];
    println!("{{\n{}\n}}", rows.join(",\n"));
}
