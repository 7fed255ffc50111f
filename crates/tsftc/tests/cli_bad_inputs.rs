//! The bad inputs of issue 15 (items 3, 4 and 5's divergence), end to end: each is refused
//! with exit code 2 and a message naming the file and the cause, or, for a diverging loop,
//! fails (exit 1) saying where it diverged.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn tsftc(args: &[&str], cwd: &Path) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tsftc"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the binary runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A short case whose first fault is `fault` (a TOML inline table).
fn case_with_fault(fault: &str) -> String {
    format!(
        r#"name = "bad"
[fit]
samples = 12
[scenario]
duration = 2.0
step = 0.01
x0 = [0.0, 0.0]
known_input = [{{ kind = "constant", value = 0.0 }}]
disturbance = [{{ kind = "constant", value = 0.0 }}]
faults = [{fault}, {{ kind = "constant", value = 0.0 }}]
"#
    )
}

fn design_json(dir: &Path) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_tsftc"))
        .args(["design", "--json", "--out", "d"])
        .current_dir(dir)
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_design_with_an_empty_plant_is_refused_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut d = design_json(dir.path());
    // the issue found this with loop_data.plant.A; the plant is now stored once, at "plant"
    d["plant"]["A"] = serde_json::json!([]);
    std::fs::write(dir.path().join("bad.json"), d.to_string()).unwrap();
    let (code, err) = tsftc(&["verify", "bad.json"], dir.path());
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("bad.json: not a design file: plant: no vertex matrices"),
        "{err}"
    );
}

#[test]
fn formula_errors_name_the_signal_the_time_and_what_is_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases = [
        (
            r#"{ kind = "formula", expr = "0/0" }"#,
            "faults[0] is NaN at t = 0 s",
        ),
        (
            r#"{ kind = "formula", expr = "exp(1000*t)" }"#,
            "faults[0] is inf at t = 0.71 s",
        ),
        (
            r#"{ kind = "formula", expr = "0.1*foo(t)" }"#,
            "unknown name 'foo' at character 5; allowed: the variable t",
        ),
    ];
    for (fault, want) in cases {
        std::fs::write(d.join("c.toml"), case_with_fault(fault)).unwrap();
        // read when the case is read: `fit` refuses it before fitting
        let (code, err) = tsftc(&["fit", "c.toml", "--out", "o"], d);
        assert_eq!(code, Some(2), "{fault}: {err}");
        assert!(
            err.contains("c.toml") && err.contains(want),
            "{fault}: {err}"
        );
        assert!(err.contains("line 4"), "names the [scenario] line: {err}");
    }
}

#[test]
fn a_huge_formula_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let huge = vec!["t"; 200_000].join("+");
    let fault = format!(r#"{{ kind = "formula", expr = "{huge}" }}"#);
    std::fs::write(dir.path().join("c.toml"), case_with_fault(&fault)).unwrap();
    let started = Instant::now();
    let (code, err) = tsftc(&["fit", "c.toml", "--out", "o"], dir.path());
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("399999 characters, at most 2000 are allowed"),
        "{err}"
    );
    // parsing it took over a minute before the bound
    assert!(started.elapsed().as_secs_f64() < 10.0);
    assert!(
        err.len() < 2000,
        "the message quotes only the formula's start"
    );
}

#[test]
fn a_diverging_loop_says_diverged_at_t() {
    let dir = tempfile::tempdir().unwrap();
    let mut d = design_json(dir.path());
    // positive feedback, the issue's K = +5
    for gain in d["controller"]["K"].as_array_mut().unwrap() {
        for row in gain.as_array_mut().unwrap() {
            for k in row.as_array_mut().unwrap() {
                *k = serde_json::json!(5.0);
            }
        }
    }
    std::fs::write(dir.path().join("k5.json"), d.to_string()).unwrap();
    let (code, err) = tsftc(
        &[
            "simulate",
            "vehicle-paper",
            "--design",
            "k5.json",
            "--out",
            "o",
        ],
        dir.path(),
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("diverged at t = "), "{err}");
    assert!(!err.contains("no rule fires"), "{err}");
}

#[test]
fn a_design_whose_observer_does_not_fit_its_plant_is_refused_naming_the_matrix() {
    let dir = tempfile::tempdir().unwrap();
    let mut d = design_json(dir.path());
    // one row too many in T M_2's M_2
    d["observer"]["M"][1]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!([0.0, 0.0, 0.0, 0.0]));
    std::fs::write(dir.path().join("bad.json"), d.to_string()).unwrap();
    for args in [
        vec!["verify", "bad.json"],
        vec!["simulate", "--design", "bad.json", "--out", "s"],
    ] {
        let (code, err) = tsftc(&args, dir.path());
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains("bad.json: not a consistent design file: observer.M[1] is 5×4"),
            "{args:?}: {err}"
        );
    }
}

/// `--force` belongs to the commands that write an output directory (issue 36 item 11): the
/// others refuse it as an unknown argument (exit 2) instead of listing and ignoring it.
#[test]
fn force_is_an_option_only_of_the_commands_that_write_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        vec!["verify", "d.json", "--force"],
        vec!["analyze", "m.json", "--force"],
        vec!["bench", "--force"],
        vec!["cases", "--force"],
        vec!["synth", "controller", "m.json", "--force"],
    ] {
        let (code, err) = tsftc(&args, dir.path());
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains("--force"), "{args:?}: {err}");
    }
    for sub in ["run", "fit", "design", "simulate", "campaign", "sweep"] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_tsftc"))
            .args([sub, "--help"])
            .output()
            .unwrap();
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("--force"),
            "{sub}"
        );
    }
}

/// A bare number where a campaign distribution belongs says what to write instead.
#[test]
fn a_number_for_a_distribution_shows_the_table_that_fixes_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("c.toml"),
        "name = \"c\"\n[campaign]\nmass = 1800.0\n",
    )
    .unwrap();
    let (code, err) = tsftc(&["campaign", "c.toml", "--runs", "1"], dir.path());
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("c.toml") && err.contains(r#"{ dist = "fixed", value = 1800.0 }"#),
        "{err}"
    );
}

#[test]
fn writing_into_a_missing_directory_names_the_directory() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = tsftc(
        &[
            "cases",
            "--write",
            "vehicle-paper",
            "--to",
            "missing/mine.toml",
        ],
        dir.path(),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("the directory missing does not exist"),
        "names the directory, not a temporary file: {err}"
    );
    assert!(!dir.path().join("missing").exists(), "nothing created");
}

/// `tsftc cases --schema | head -1`: the reader closes the pipe early. The process ends
/// quietly (SIGPIPE's default action on Unix) instead of panicking in `print!`.
#[cfg(unix)]
#[test]
fn a_closed_pipe_is_not_a_panic() {
    use std::io::Read;
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_tsftc"))
        .args(["cases", "--schema"])
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    // read one byte, then close the pipe before the ~100 kB schema is written
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 1];
    stdout.read_exact(&mut first).unwrap();
    drop(stdout);
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(status.code(), Some(101), "a panic's exit code: {err}");
}
