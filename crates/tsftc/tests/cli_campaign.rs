//! `tsftc campaign`: determinism across threads and shards, zero spread = simulate, replay, and
//! bad [campaign] sections.

mod common;
use common::tsftc;

fn ok(o: std::process::Output) -> std::process::Output {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

#[test]
fn results_do_not_depend_on_threads_or_shards() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let single = ok(tsftc(
        &[
            "campaign",
            "--runs",
            "9",
            "--seed",
            "5",
            "--threads",
            "1",
            "--out",
            "t1",
        ],
        d,
    ));
    // stderr is a pipe here: the progress bar stays out of logs
    let log = String::from_utf8_lossy(&single.stderr);
    assert!(
        !log.contains("runs/s, ETA"),
        "progress bar in a pipe: {log}"
    );
    ok(tsftc(
        &[
            "campaign",
            "--runs",
            "9",
            "--seed",
            "5",
            "--threads",
            "2",
            "--out",
            "t2",
        ],
        d,
    ));
    for k in 0..3 {
        ok(tsftc(
            &[
                "campaign",
                "--runs",
                "9",
                "--seed",
                "5",
                "--shard",
                &format!("{k}/3"),
                "--out",
                "shards",
            ],
            d,
        ));
    }
    ok(tsftc(
        &["campaign", "merge", "shards", "--out", "merged"],
        d,
    ));
    let t1 = std::fs::read_to_string(d.join("t1/runs.csv")).unwrap();
    assert_eq!(t1.lines().count(), 10);
    assert_eq!(
        t1,
        std::fs::read_to_string(d.join("t2/runs.csv")).unwrap(),
        "1 vs 2 threads"
    );
    assert_eq!(
        t1,
        std::fs::read_to_string(d.join("merged/runs.csv")).unwrap(),
        "3 shards merged vs unsharded"
    );
    // a missing shard is an error
    std::fs::remove_file(d.join("shards/shard-1-of-3.json")).unwrap();
    assert_eq!(
        tsftc(&["campaign", "merge", "shards", "--out", "m2"], d)
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn zero_spread_reproduces_simulate_and_replay_reproduces_a_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let case = r#"name = "zero"
[campaign]
integrator = "rk4"
mu_peak = { dist = "fixed", value = 1.0 }
speed = { dist = "fixed", value = 20.0 }
mass = { dist = "fixed", value = 1500.0 }
yaw_inertia = { dist = "fixed", value = 3000.0 }
disturbance_scale = { dist = "fixed", value = 1.0 }
disturbance_shift = { dist = "fixed", value = 0.0 }
fault_kinds = ["paper"]
"#;
    std::fs::write(d.join("zero.toml"), case).unwrap();
    ok(tsftc(
        &["campaign", "zero.toml", "--runs", "2", "--out", "c"],
        d,
    ));
    let m: serde_json::Value = serde_json::from_slice(
        &ok(tsftc(&["simulate", "zero.toml", "--out", "s", "--json"], d)).stdout,
    )
    .unwrap();
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("c/campaign.json")).unwrap()).unwrap();
    let rec = &c["records"][0];
    let est = m["simulations"]["ftc_faults"]["est_err_r"]["max"]
        .as_f64()
        .unwrap();
    let dev = m["simulations"]["noftc_faults"]["dev_r"]["max"]
        .as_f64()
        .unwrap();
    let metric = |rec: &serde_json::Value, run: &str, m: &str| {
        rec["loops"][run]["metrics"][m].as_f64().unwrap()
    };
    assert_eq!(
        metric(rec, "ftc_faults", "est_err_r"),
        est,
        "zero-spread FTC estimation error"
    );
    assert_eq!(
        metric(rec, "noftc_faults", "dev_r"),
        dev,
        "zero-spread no-FTC deviation"
    );
    // replay of the listed worst run gives the same record
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("c/summary.json")).unwrap()).unwrap();
    let worst = summary["worst"][0]["index"].as_u64().unwrap() as usize;
    let replay: serde_json::Value = serde_json::from_slice(
        &ok(tsftc(
            &[
                "simulate",
                "zero.toml",
                "--replay",
                &worst.to_string(),
                "--out",
                "r",
                "--json",
            ],
            d,
        ))
        .stdout,
    )
    .unwrap();
    // replay.json holds the record, its seed and its sampled parameters by name
    assert_eq!(replay["record"], c["records"][worst]);
    assert_eq!(replay["seed"], c["seed"]);
    assert_eq!(
        replay["parameters"]["mu_peak"],
        replay["record"]["params"][0]
    );
    // and its figure: β, r and u of every loop
    for ext in ["png", "svg"] {
        let f = d.join(format!("r/replay.{ext}"));
        assert!(
            std::fs::metadata(&f)
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{f:?}"
        );
    }
    let svg = std::fs::read_to_string(d.join("r/replay.svg")).unwrap();
    for law in ["ftc_faults", "noftc_faults", "open_loop"] {
        assert!(svg.contains(law), "{law} missing from the replay figure");
    }
}

#[test]
fn bad_campaign_sections_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "neg.toml",
            "[campaign]\nspeed = { dist = \"normal\", mean = 20.0, std = -1.0 }\n",
            "std",
        ),
        (
            "empty.toml",
            "[campaign]\nfault_channel = { dist = \"choice\", options = [] }\n",
            "empty choice",
        ),
        (
            "bounds.toml",
            "[campaign]\nmass = { dist = \"uniform\", low = 2000.0, high = 1000.0 }\n",
            "lower bound",
        ),
        (
            "kind.toml",
            "[campaign]\nfault_kinds = [\"meteor\"]\n",
            "meteor",
        ),
        ("atol.toml", "[campaign]\natol = -1e-8\n", "atol"),
        ("rtol.toml", "[campaign]\nrtol = 0.0\n", "rtol"),
    ];
    for (file, text, needle) in cases {
        std::fs::write(dir.path().join(file), format!("name = \"b\"\n{text}")).unwrap();
        let o = tsftc(&["campaign", file, "--runs", "1"], dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(needle), "{file}: {err}");
    }
    assert_eq!(
        tsftc(&["campaign", "--shard", "3/3", "--runs", "1"], dir.path())
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn inputs_that_would_run_away_are_refused_with_their_bound() {
    let dir = tempfile::tempdir().unwrap();
    // more runs than one process may hold, and the same campaign split so each shard holds less
    let o = tsftc(&["campaign", "--runs", "2000001"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("1000000") && err.contains("--shard"), "{err}");
    // a fit of 10⁸ samples would run for minutes with no word
    std::fs::write(
        dir.path().join("big.toml"),
        "name = \"big\"\n[fit]\nsamples = 100000000\n",
    )
    .unwrap();
    let o = tsftc(&["fit", "big.toml"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("samples") && err.contains("10000"), "{err}");
}

#[test]
fn the_printed_replay_command_works_as_printed_for_a_case_file() {
    let dir = tempfile::tempdir().unwrap();
    let o = tsftc(
        &[
            "cases",
            "--write",
            "vehicle-redundant",
            "--to",
            "my car.toml",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = tsftc(
        &["campaign", "my car.toml", "--runs", "3", "--out", "c"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("c/summary.json")).unwrap()).unwrap();
    let command = summary["worst"][0]["replay"].as_str().unwrap().to_string();
    // the case's path is absolute (quoted for the space), so the command works from anywhere
    let path = std::fs::canonicalize(dir.path().join("my car.toml")).unwrap();
    assert!(
        command.starts_with(&format!("tsftc simulate '{}' --replay ", path.display())),
        "{command}"
    );
    // run it through a shell exactly as printed, with `tsftc` the binary under test, from
    // another directory than the campaign's
    let elsewhere = tempfile::tempdir().unwrap();
    let line = command.replacen("tsftc", env!("CARGO_BIN_EXE_tsftc"), 1) + " --out r --json";
    let o = std::process::Command::new("sh")
        .args(["-c", &line])
        .current_dir(elsewhere.path())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{line}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let replay: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // the sampled parameters are labelled
    assert!(replay["parameters"]["mu_peak"].is_number(), "{replay}");
    assert_eq!(
        replay["parameters"].as_object().unwrap().len(),
        replay["record"]["params"].as_array().unwrap().len()
    );
}

#[test]
fn a_shard_record_without_its_parameters_is_refused_naming_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let o = tsftc(
        &["campaign", "--runs", "2", "--shard", "0/1", "--out", "s"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut shard: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s/shard-0-of-1.json")).unwrap())
            .unwrap();
    shard["records"][1]["params"] = serde_json::json!([]);
    std::fs::write(dir.path().join("bad.json"), shard.to_string()).unwrap();
    let o = tsftc(&["campaign", "merge", "bad.json", "--out", "m"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.json: run 1: its record must hold the 14 sampled parameters (mu_peak"),
        "{err}"
    );
}

fn csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

#[test]
fn a_campaign_judges_four_laws_around_the_cases_own_car() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // a heavier, faster car than the paper's: the plants are sampled around it
    std::fs::write(
        d.join("heavy.toml"),
        "name = \"heavy\"\n[vehicle]\nmass = 1800.0\nyaw_inertia = 3600.0\nspeed = 25.0\n",
    )
    .unwrap();
    let o = ok(tsftc(
        &["campaign", "heavy.toml", "--runs", "10", "--out", "c"],
        d,
    ));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for law in [
        "FTC with faults",
        "FTC without faults",
        "no FTC with faults",
        "u = 0",
    ] {
        assert!(stdout.contains(law), "{stdout}");
    }
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("c/summary.json")).unwrap()).unwrap();
    let (header, rows) = csv(&std::fs::read_to_string(d.join("c/runs.csv")).unwrap());
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for law in ["ftc_faults", "ftc_faultfree", "noftc_faults", "open_loop"] {
        let rate = s["pass_rate"][law].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{law}: {rate}");
        // the rate is the fraction of passing rows of the law's column
        let passed = rows
            .iter()
            .filter(|r| r[col(&format!("{law}_pass"))] == "true");
        assert_eq!(rate, passed.count() as f64 / rows.len() as f64, "{law}");
        for m in ["max_beta", "max_r", "est_err_r", "dev_r", "u_rms", "max_u"] {
            col(&format!("{law}_{m}"));
        }
    }
    for r in &rows {
        let v = |name: &str| r[col(name)].parse::<f64>().unwrap();
        assert_eq!(v("open_loop_max_u"), 0.0);
        assert_eq!(v("ftc_faultfree_dev_r"), 0.0, "the reference itself");
        assert!((1680.0..=1980.0).contains(&v("mass")), "{}", v("mass"));
        assert!((20.0..=30.0).contains(&v("speed")), "{}", v("speed"));
    }
    // the distributions in force are recorded, and max_dev_r of FTC is declared void
    assert_eq!(s["distributions"]["mass"]["low"], 1680.0);
    assert_eq!(s["distributions"]["speed"]["mean"], 25.0);
    let void = s["criteria"]["max_dev_r"]["void"].as_array().unwrap();
    assert!(void.iter().any(|v| v["law"] == "ftc_faults"), "{void:?}");
    assert!(s["criteria"]["max_beta"]["meaning"].is_string());
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("c/campaign.json")).unwrap()).unwrap();
    assert_eq!(c["settings"]["distributions"]["mass"]["high"], 1980.0);
}

#[test]
fn steering_scale_and_shift_equal_the_scaled_and_delayed_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenario = |amplitude: f64, on: f64, off: f64| {
        format!(
            "[scenario]\nduration = 20.0\nstep = 0.001\nx0 = [0.01, 0.05]\n\
             known_input = [{{ kind = \"sine\", amplitude = {amplitude}, frequency_hz = 0.25, on = {on}, off = {off}, ramp = 1.0 }}]\n\
             disturbance = [{{ kind = \"trapezoid\", level = 1.5, start = 5.0, end = 7.0, ramp = 0.5 }}]\n\
             faults = [{{ kind = \"constant\", value = 0.0 }}, {{ kind = \"ramp\", from = 12.0, slope = 0.1 }}]\n"
        )
    };
    let fixed = |v: f64| format!("{{ dist = \"fixed\", value = {v} }}");
    let campaign = format!(
        "name = \"steer\"\n{}[campaign]\nintegrator = \"rk4\"\nmu_peak = {}\nspeed = {}\nmass = {}\nyaw_inertia = {}\ndisturbance_scale = {}\ndisturbance_shift = {}\nsteer_scale = {}\nsteer_shift = {}\nfault_kinds = [\"paper\"]\n",
        scenario(0.04, 1.0, 19.0),
        fixed(1.0),
        fixed(20.0),
        fixed(1500.0),
        fixed(3000.0),
        fixed(1.0),
        fixed(0.0),
        fixed(2.0),
        fixed(0.5)
    );
    std::fs::write(d.join("c.toml"), campaign).unwrap();
    std::fs::write(
        d.join("s.toml"),
        format!("name = \"steer\"\n{}", scenario(0.08, 1.5, 19.5)),
    )
    .unwrap();
    ok(tsftc(
        &["campaign", "c.toml", "--runs", "1", "--out", "c"],
        d,
    ));
    let m: serde_json::Value = serde_json::from_slice(
        &ok(tsftc(&["simulate", "s.toml", "--out", "s", "--json"], d)).stdout,
    )
    .unwrap();
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("c/campaign.json")).unwrap()).unwrap();
    let rec = &c["records"][0];
    let sims = &m["simulations"];
    let metric = |run: &str, m: &str| rec["loops"][run]["metrics"][m].as_f64().unwrap();
    assert_eq!(
        metric("ftc_faults", "est_err_r"),
        sims["ftc_faults"]["est_err_r"]["max"].as_f64().unwrap()
    );
    assert_eq!(
        metric("open_loop", "max_beta"),
        sims["open_loop"]["physics"]["max_beta"].as_f64().unwrap()
    );
    assert_eq!(
        metric("noftc_faults", "max_r"),
        sims["noftc_faults"]["physics"]["max_r"].as_f64().unwrap()
    );
}

#[test]
fn the_afs_campaign_carries_the_budget_and_every_pass_rate() {
    let dir = tempfile::tempdir().unwrap();
    let o = tsftc(
        &["campaign", "vehicle-afs", "--runs", "12", "--out", "afs"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("afs/summary.json")).unwrap())
            .unwrap();
    for law in ["ftc_faults", "ftc_faultfree", "noftc_faults", "open_loop"] {
        let r = s["pass_rate"][law].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&r), "{law}: {r}");
    }
    let b = &s["certified_budget"];
    assert!(b["steer_rad"].as_f64().unwrap() > 0.0);
    assert_eq!(b["disturbance_unit"], "kN·m");
    assert_eq!(b["speed_range"], serde_json::json!([15.0, 30.0]));
    let counts = &s["budget"];
    let inside = counts["inside"]["runs"].as_u64().unwrap();
    let outside = counts["outside"]["runs"].as_u64().unwrap();
    assert_eq!(inside + outside, 12);
    assert_eq!(counts["failures_inside"], 0);
    let csv = std::fs::read_to_string(dir.path().join("afs/runs.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "inside_budget").unwrap();
    let marked = csv
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(col) == Some("true"))
        .count() as u64;
    assert_eq!(marked, inside);
}
