//! `tsftc bench --json`: the keys are a contract; the figures are timed, so only their sanity is
//! checked here (performance targets live in the bench itself, never in tests).

use std::process::Command;

/// `tsftc bench --json --campaign-runs RUNS` in a fresh directory, its stdout parsed.
fn bench_json(runs: &str) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tsftc"))
        .args(["bench", "--json", "--campaign-runs", runs])
        .current_dir(dir.path())
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

#[test]
fn bench_json_has_every_contract_key() {
    let v = bench_json("4");
    for key in [
        "fit_s",
        "observer_build_s",
        "observer_solve_s",
        "controller_s",
        "certificate_s",
        "simulate_20s_s",
        "simulate_20s_dp45_s",
        "rhs_floor_80000_s",
        "campaign_1000_s",
        "campaign_runs_per_s",
    ] {
        let s = v[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} missing in {v}"));
        assert!(s.is_finite() && s > 0.0, "{key} = {s}");
    }
    // RK4 at 1 kHz over 20 s: four evaluations per step, plus a few at switch-time samples
    let rhs = v["simulate_20s_rhs"].as_u64().unwrap();
    assert!((80_000..80_100).contains(&rhs), "{rhs} rhs");
    assert!(v["simulate_20s_dp45_rhs"].as_u64().unwrap() < rhs / 10);
    assert_eq!(v["campaign_runs"].as_u64(), Some(4));
    // four closed loops of 20 s, each sampled every 50 ms from its dense output at one
    // evaluation per sample: at least 4 × 400 evaluations per run whose loops all finish (a
    // diverged loop is not counted; none of this case's first runs diverges)
    let per_run = v["campaign_rhs_per_run"].as_f64().unwrap();
    assert!(per_run >= 4.0 * 400.0, "{per_run} evaluations per run");
    let share = v["campaign_noise_rhs_share"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&share), "noise share {share}");
    let bound = v["campaign_floor_runs_per_s"].as_f64().unwrap();
    assert!(bound.is_finite() && bound > 0.0, "floor bound {bound}");
    assert!(v["threads"].as_u64().unwrap() >= 1);
}

#[test]
fn bench_without_a_campaign_writes_its_campaign_keys_as_null() {
    let v = bench_json("0");
    assert_eq!(v["campaign_runs"].as_u64(), Some(0));
    for key in [
        "campaign_1000_s",
        "campaign_runs_per_s",
        "campaign_rhs_per_run",
        "campaign_noise_rhs_share",
        "campaign_floor_runs_per_s",
    ] {
        assert!(v[key].is_null(), "{key} = {} without a campaign", v[key]);
    }
    assert!(v["simulate_20s_s"].as_f64().unwrap() > 0.0);
}
