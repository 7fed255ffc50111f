//! A `[ts]` case on the command line: design, verify, simulate, campaign and run of the embedded
//! `pendulum-ts` and of a case file; files of the wrong kind are input errors that say what they
//! are.

mod common;
use common::tsftc;

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A small [ts] case of one's own: a damped pendulum linearised in two sectors, the angle
/// sensor fault-free and the rate sensor faulty (the README's example).
const SMALL: &str = r#"
name = "damped-pendulum"
[ts]
states = [{ name = "phi", unit = "rad" }, { name = "phidot", unit = "rad/s" }]
inputs = [{ name = "torque", unit = "N·m" }]
A = [[[0.0, 1.0], [-9.81, -0.5]], [[0.0, 1.0], [-6.25, -0.5]]]
B = [[[0.0], [1.0]], [[0.0], [1.0]]]
C = [[1.0, 0.0], [0.0, 1.0]]
Bd = [[0.0], [1.0]]
Df = [[0.0], [1.0]]
memberships = [{ kind = "sector", lo = 0.0, hi = 1.5708, upper = false },
               { kind = "sector", lo = 0.0, hi = 1.5708, upper = true }]
premise = { name = "|phi|", state = 1, abs = true, domain = [0.0, 1.5708] }
[observer]
structure = "injection"
[scenario]
duration = 10.0
step = 0.001
x0 = [0.4, 0.0]
known_input = [{ kind = "constant", value = 0.0 }]
disturbance = [{ kind = "trapezoid", level = 0.5, start = 5.0, end = 6.0, ramp = 0.1 }]
faults = [{ kind = "step", at = 2.0, before = 0.0, after = 0.3 }]
"#;

#[test]
fn a_small_ts_case_of_ones_own_runs_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("mine.toml"), SMALL).unwrap();
    let o = tsftc(&["run", "mine.toml", "--out", "r"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let r = dir.path().join("r");
    for f in [
        "report.html",
        "summary.json",
        "design.json",
        "fig5-states.png",
        "traces/ftc_faults.csv",
    ] {
        assert!(r.join(f).exists(), "{f}");
    }
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(r.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["certificate"]["verified"], true);
    let html = std::fs::read_to_string(r.join("report.html")).unwrap();
    assert!(html.contains("the T–S model of [ts]") && html.contains("|phi|"));
    // verify re-checks the written design; simulate with it reproduces the run's design
    let v = tsftc(&["verify", "r/design.json"], dir.path());
    assert!(v.status.success(), "{}", stderr(&v));
    let o = tsftc(
        &[
            "simulate",
            "mine.toml",
            "--design",
            "r/design.json",
            "--out",
            "s",
            "--json",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(m["plant"], "the T–S model of [ts]");
    assert!(
        m["simulations"]["ftc_faults"]["physics"]["final_abs_state"][0]
            .as_f64()
            .unwrap()
            < 1e-2
    );
    // a design of another plant is refused, naming what differs
    let other = SMALL.replace("-6.25", "-5.0");
    std::fs::write(dir.path().join("other.toml"), other).unwrap();
    let o = tsftc(
        &["simulate", "other.toml", "--design", "r/design.json"],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("A_i differ"), "{}", stderr(&o));
    // the campaign over perturbed matrices
    let o = tsftc(
        &["campaign", "mine.toml", "--runs", "4", "--out", "c"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.path().join("c/runs.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("ftc_faults"));
}

#[test]
fn the_pendulum_designs_and_verifies_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let o = tsftc(&["design", "pendulum-ts", "--out", "d"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("measured by fault-free sensors"), "{out}");
    let v = tsftc(&["verify", "d/design.json"], dir.path());
    assert!(v.status.success(), "{}", stderr(&v));
    let o = tsftc(&["cases"], dir.path());
    assert!(String::from_utf8_lossy(&o.stdout).contains("pendulum-ts"));
    let o = tsftc(&["fit", "pendulum-ts"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nothing to fit"), "{}", stderr(&o));
}

#[test]
fn files_of_the_wrong_kind_say_what_they_are() {
    let dir = tempfile::tempdir().unwrap();
    let model = r#"{"A": [[[0.0, 1.0], [-2.0, -1.0]]], "B": [[[0.0], [1.0]]], "C": [[1.0, 0.0], [0.0, 1.0]]}"#;
    std::fs::write(dir.path().join("model.json"), model).unwrap();
    // a MODEL.json given to run
    let o = tsftc(&["run", "model.json"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("looks like JSON") && e.contains("[ts] section"),
        "{e}"
    );
    // a MODEL.json and a synth answer given to verify
    let o = tsftc(&["verify", "model.json"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("a MODEL.json"), "{}", stderr(&o));
    let o = tsftc(&["synth", "controller", "model.json", "--json"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(dir.path().join("k.json"), &o.stdout).unwrap();
    let o = tsftc(&["verify", "k.json"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("tsftc synth controller|observer") && e.contains("[ts] section"),
        "{e}"
    );
    // a bad [ts] section: exit 2 naming the key
    let bad = SMALL.replace("state = 1, abs", "state = 5, abs");
    std::fs::write(dir.path().join("bad.toml"), bad).unwrap();
    let o = tsftc(&["design", "bad.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("[ts] premise.state"), "{}", stderr(&o));
}

/// A stage that refuses the case's settings after the case was read (here the paper observer
/// structure, which needs a fault on every sensor) is bad input that names the case file
/// (found by the fuzz properties over the `[ts]` cases).
#[test]
fn a_stage_refusing_the_case_names_the_case_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = pipeline::case::EMBEDDED_TS
        .iter()
        .find(|(n, _)| *n == "pendulum-ts")
        .unwrap()
        .1
        .replacen("structure = \"injection\"", "structure = \"paper\"", 1);
    std::fs::write(dir.path().join("paper-structure.toml"), text).unwrap();
    for cmd in ["design", "run"] {
        let o = tsftc(&[cmd, "paper-structure.toml", "--out", "o"], dir.path());
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains("paper-structure.toml: observer (paper structure)"),
            "{e}"
        );
    }
}

/// A `[ts]` campaign in shards: the merged shards are the unsharded campaign run for run (a
/// diverged run's ∞ survives the files: `json_float`'s tests); an incomplete set, a shard given twice,
/// shards of two campaigns and a shard without runs are input errors naming the cause.
#[test]
fn a_ts_campaign_in_shards_merges_into_the_whole_campaign() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = |args: &[&str]| {
        let o = tsftc(args, d);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        o
    };
    let refused = |args: &[&str], why: &str| {
        let o = tsftc(args, d);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stderr(&o).contains(why), "{args:?}: {}", stderr(&o));
    };
    let common = ["campaign", "pendulum-sector", "--runs", "13", "--seed", "4"];
    run(&[&common[..], &["--out", "whole"]].concat());
    for k in 0..3 {
        let shard = format!("{k}/3");
        let o = run(&[&common[..], &["--shard", &shard, "--out", "shards"]].concat());
        assert!(
            String::from_utf8_lossy(&o.stdout).contains(&format!("shard {shard}")),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
    }
    run(&["campaign", "merge", "shards", "--out", "merged"]);
    let read = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
    assert_eq!(read("merged/runs.csv"), read("whole/runs.csv"));
    let json = |p: &str| serde_json::from_str::<serde_json::Value>(&read(p)).unwrap();
    let (merged, whole) = (json("merged/campaign.json"), json("whole/campaign.json"));
    assert_eq!(merged["records"], whole["records"]);
    let summary = |p: &str| json(p)["pass_rate"].clone();
    assert_eq!(
        summary("merged/summary.json"),
        summary("whole/summary.json")
    );
    assert_eq!(merged["shard"], serde_json::json!([0, 1]));

    refused(
        &[
            "campaign",
            "merge",
            "shards/shard-0-of-3.json",
            "shards/shard-2-of-3.json",
            "--out",
            "m1",
        ],
        "shard 1/3 of the split into 3 not given",
    );
    refused(
        &[
            "campaign",
            "merge",
            "shards",
            "shards/shard-1-of-3.json",
            "--out",
            "m2",
        ],
        "shard 1/3 is given twice",
    );
    run(&[
        "campaign",
        "three-tank",
        "--runs",
        "4",
        "--shard",
        "0/3",
        "--out",
        "tank",
    ]);
    refused(
        &[
            "campaign",
            "merge",
            "shards/shard-0-of-3.json",
            "tank",
            "--out",
            "m3",
        ],
        "from another campaign",
    );
    run(&[
        "campaign", "--runs", "4", "--shard", "0/3", "--out", "vehicle",
    ]);
    refused(
        &["campaign", "merge", "shards", "vehicle", "--out", "m4"],
        "from another campaign",
    );
    refused(
        &[
            "campaign",
            "pendulum-sector",
            "--runs",
            "2",
            "--shard",
            "2/3",
            "--out",
            "none",
        ],
        "holds no run",
    );
    // damaged shard files: a record without one of the laws, an absurd split
    let original = read("shards/shard-0-of-3.json");
    std::fs::create_dir(d.join("bad")).unwrap();
    let edited = |from: &str, to: &str| {
        assert!(original.contains(from), "{from}");
        std::fs::write(
            d.join("bad/shard-0-of-3.json"),
            original.replacen(from, to, 1),
        )
        .unwrap();
    };
    edited(r#""open_loop": {"#, r#""open loop": {"#);
    refused(
        &["campaign", "merge", "bad", "--out", "m5"],
        "for each loop of ftc_faults, ftc_faultfree, noftc_faults, open_loop",
    );
    edited(
        r#""shard": [
    0,
    3
  ]"#,
        r#""shard": [0, 1000000000000000]"#,
    );
    refused(
        &["campaign", "merge", "bad", "--out", "m6"],
        "a split into 1000000000000000 shards",
    );
    // shards of one case file that was edited between them are two campaigns
    run(&["cases", "--write", "pendulum-sector", "--to", "p.toml"]);
    run(&[
        "campaign", "p.toml", "--runs", "4", "--shard", "0/2", "--out", "edit",
    ]);
    let text = read("p.toml");
    assert!(text.contains("c = 0.5"), "{text}");
    std::fs::write(d.join("p.toml"), text.replacen("c = 0.5", "c = 0.6", 1)).unwrap();
    run(&[
        "campaign", "p.toml", "--runs", "4", "--shard", "1/2", "--out", "edit",
    ]);
    refused(
        &["campaign", "merge", "edit", "--out", "m7"],
        "an edited case file",
    );
}
