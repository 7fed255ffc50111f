//! `tsftc simulate` end to end: the structural facts of METHOD.md §3 on the whole chain, the
//! integrator cross-check, and the T–S plant with zero initial error.

mod common;
use common::tsftc;

fn metrics(dir: &std::path::Path, case: &str, out: &str) -> serde_json::Value {
    let o = tsftc(&["simulate", case, "--out", out, "--json"], dir);
    assert!(
        o.status.success(),
        "{case}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn read_csv(path: &std::path::Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    (
        header,
        lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect(),
    )
}

#[test]
fn paper_structure_ftc_ignores_the_faults_and_injection_estimates_better() {
    let dir = tempfile::tempdir().unwrap();
    let paper = metrics(dir.path(), "vehicle-paper", "p");
    let inv = paper["ftc_fault_invariance"].as_array().unwrap();
    assert!(
        inv[0].as_f64().unwrap() <= 1e-12 && inv[1].as_f64().unwrap() <= 1e-12,
        "FTC runs differ: {inv:?}"
    );
    // ... while the no-FTC loop does react to the faults
    assert!(
        paper["simulations"]["noftc_faults"]["dev_r"]["max"]
            .as_f64()
            .unwrap()
            > 1e-2
    );
    for run in [
        "ftc_faults",
        "ftc_faultfree",
        "noftc_faults",
        "noftc_faultfree",
        "open_loop",
    ] {
        for m in [
            "est_err_beta",
            "est_err_r",
            "fault_err_1",
            "fault_err_2",
            "dev_beta",
            "dev_r",
            "u",
        ] {
            assert!(paper["simulations"][run][m]["rms"].is_number(), "{run}.{m}");
        }
    }
    let redundant = metrics(dir.path(), "vehicle-redundant", "r");
    let (p_err, r_err) = (
        paper["simulations"]["ftc_faults"]["est_err_r"]["rms"]
            .as_f64()
            .unwrap(),
        redundant["simulations"]["ftc_faults"]["est_err_r"]["rms"]
            .as_f64()
            .unwrap(),
    );
    assert!(r_err < p_err, "injection {r_err} vs paper {p_err}");
    for f in [
        "fig3-inputs",
        "fig4-faults-control",
        "fig5-states",
        "fig6-errors",
    ] {
        assert!(
            dir.path().join("p").join(format!("{f}.png")).exists(),
            "{f}"
        );
    }
    let (header, rows) = read_csv(&dir.path().join("p/traces/ftc_faults.csv"));
    assert_eq!(header[0], "t (s)");
    assert_eq!(rows.len(), 20_001);
}

#[test]
fn rk4_and_dormand_prince_agree_on_the_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("dp.toml"),
        "name = \"dp\"\n[simulation]\nintegrator = \"dp45\"\nrtol = 1e-9\n",
    )
    .unwrap();
    metrics(dir.path(), "vehicle-paper", "rk");
    metrics(dir.path(), "dp.toml", "dp");
    for run in ["ftc_faults", "noftc_faults"] {
        let (h, a) = read_csv(&dir.path().join(format!("rk/traces/{run}.csv")));
        let (_, b) = read_csv(&dir.path().join(format!("dp/traces/{run}.csv")));
        assert_eq!(a.len(), b.len());
        let cols: Vec<usize> = ["beta (rad)", "r (rad/s)"]
            .iter()
            .map(|c| h.iter().position(|x| x == c).unwrap())
            .collect();
        let worst = a
            .iter()
            .zip(&b)
            .flat_map(|(x, y)| cols.iter().map(move |&k| (x[k] - y[k]).abs()))
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "{run}: RK4 vs DP45 differ by {worst}");
    }
}

#[test]
fn ts_plant_with_zero_initial_error_is_estimated_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let case = r#"name = "ts"
[simulation]
plant = "ts"
[scenario]
duration = 10.0
step = 0.001
x0 = [0.0, 0.0]
known_input = [{ kind = "sine", amplitude = 0.04, frequency_hz = 0.25, on = 1.0, off = 9.0, ramp = 1.0 }]
disturbance = [{ kind = "constant", value = 0.0 }]
faults = [{ kind = "step", at = 3.0, before = 0.0, after = 0.2 }, { kind = "ramp", from = 5.0, slope = 0.05 }]
"#;
    std::fs::write(dir.path().join("ts.toml"), case).unwrap();
    let m = metrics(dir.path(), "ts.toml", "ts");
    for key in ["est_err_beta", "est_err_r", "fault_err_1", "fault_err_2"] {
        let v = m["simulations"]["ftc_faults"][key]["max"].as_f64().unwrap();
        assert!(v < 1e-9, "{key}: {v}");
    }
    // stuck-at and seeded noise faults: the error dynamics (E1) do not contain f at all
    let case = r#"name = "ts2"
[simulation]
plant = "ts"
[scenario]
duration = 10.0
step = 0.001
x0 = [0.0, 0.0]
known_input = [{ kind = "sine", amplitude = 0.04, frequency_hz = 0.25, on = 1.0, off = 9.0, ramp = 1.0 }]
disturbance = [{ kind = "constant", value = 0.0 }]
faults = [{ kind = "constant", value = 0.0 }, { kind = "noise", std = 0.02, seed = 42, hold = 0.001 }]
stuck = [{ sensor = 1, from = 2.0, to = 6.0 }]
"#;
    std::fs::write(dir.path().join("ts2.toml"), case).unwrap();
    let m = metrics(dir.path(), "ts2.toml", "ts2");
    for key in ["est_err_beta", "est_err_r", "fault_err_1", "fault_err_2"] {
        let v = m["simulations"]["ftc_faults"][key]["max"].as_f64().unwrap();
        assert!(v < 1e-9, "stuck/noise {key}: {v}");
    }
    let (h, rows) = read_csv(&dir.path().join("ts2/traces/noftc_faults.csv"));
    let f1 = h.iter().position(|c| c == "f1 (rad/s)").unwrap();
    let f2 = h.iter().position(|c| c == "f2 (rad/s)").unwrap();
    // the stuck sensor shows up as an effective fault on channel 1 only while stuck
    assert!(rows
        .iter()
        .filter(|r| r[0] > 2.5 && r[0] < 5.5)
        .any(|r| r[f1].abs() > 1e-4));
    assert!(rows
        .iter()
        .filter(|r| r[0] < 1.9 || r[0] > 6.1)
        .all(|r| r[f1].abs() < 1e-12));
    assert!(rows.iter().any(|r| r[f2].abs() > 1e-3), "noise present");
    // on the nonlinear plant the remaining error is the T–S approximation error
    let nl = metrics(dir.path(), "vehicle-paper", "nl");
    assert!(
        nl["simulations"]["ftc_faults"]["est_err_r"]["max"]
            .as_f64()
            .unwrap()
            > 1e-3
    );
}

#[test]
fn bad_scenarios_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let case = "name = \"b\"\n[scenario]\nduration = 1.0\nstep = 0.001\nx0 = [0.0]\nknown_input = []\ndisturbance = []\nfaults = []\n";
    std::fs::write(dir.path().join("b.toml"), case).unwrap();
    let o = tsftc(&["simulate", "b.toml"], dir.path());
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("x0"));
    let formula = "name = \"f\"\n[scenario]\nduration = 1.0\nstep = 0.001\nx0 = [0.0, 0.0]\nknown_input = [{ kind = \"formula\", expr = \"sin(\" }]\ndisturbance = [{ kind = \"constant\", value = 0.0 }]\nfaults = [{ kind = \"constant\", value = 0.0 }, { kind = \"constant\", value = 0.0 }]\n";
    std::fs::write(dir.path().join("f.toml"), formula).unwrap();
    let o = tsftc(&["simulate", "f.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("formula"));
    let atol = "name = \"a\"\n[simulation]\nintegrator = \"dp45\"\natol = 0.0\n";
    std::fs::write(dir.path().join("a.toml"), atol).unwrap();
    let o = tsftc(&["simulate", "a.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("atol"));
}

#[test]
fn a_design_for_another_plant_is_refused_unless_that_is_the_point() {
    let dir = tempfile::tempdir().unwrap();
    let o = tsftc(&["design", "vehicle-paper", "--out", "p"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // other fault channels: the redundant case has one (gyro 1), the paper's design two
    let o = tsftc(
        &[
            "simulate",
            "vehicle-redundant",
            "--design",
            "p/design.json",
            "--out",
            "s1",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("p/design.json") && err.contains("fault channels (D_f)"),
        "{err}"
    );
    // a heavier car: the same sensors, other rule matrices
    std::fs::write(
        dir.path().join("heavy.toml"),
        "name = \"heavy\"\n[vehicle]\nmass = 1700.0\n",
    )
    .unwrap();
    let o = tsftc(
        &[
            "simulate",
            "heavy.toml",
            "--design",
            "p/design.json",
            "--out",
            "s2",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("A_1 differs") && err.contains("--plant-differs"),
        "{err}"
    );
    // on purpose: it runs, says so, and metrics.json records it
    let o = tsftc(
        &[
            "simulate",
            "heavy.toml",
            "--design",
            "p/design.json",
            "--plant-differs",
            "--out",
            "s3",
            "--json",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("warning: the design was made for another plant"));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(m["design_for_another_plant"]
        .as_str()
        .unwrap()
        .contains("A_1 differs"));
    // its own design is not flagged
    let o = tsftc(
        &[
            "simulate",
            "vehicle-paper",
            "--design",
            "p/design.json",
            "--out",
            "s4",
            "--json",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(m.get("design_for_another_plant").is_none());
}

/// `--replay` re-designs from the case, as the campaign did; a `--design` beside it would be
/// ignored, so it is refused (exit 2), for the vehicle and for a `[ts]` case alike.
#[test]
fn replay_refuses_a_design_file() {
    let dir = tempfile::tempdir().unwrap();
    for case in ["vehicle-redundant", "pendulum-sector"] {
        let o = tsftc(
            &["simulate", case, "--replay", "0", "--design", "design.json"],
            dir.path(),
        );
        assert_eq!(o.status.code(), Some(2), "{case}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("--replay re-designs from the case") && err.contains("design.json"),
            "{case}: {err}"
        );
    }
}
