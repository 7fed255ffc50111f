//! `tsftc run` end to end, `tsftc cases`, and the bad-input guarantees (exit codes, nothing lost).

mod common;
use common::tsftc;

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn run_on_both_embedded_cases_writes_a_verified_report() {
    let dir = tempfile::tempdir().unwrap();
    for case in ["vehicle-paper", "vehicle-redundant"] {
        let o = tsftc(&["run", case, "--out", case], dir.path());
        assert!(
            o.status.success(),
            "{case}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let stdout = String::from_utf8_lossy(&o.stdout);
        for stage in [
            "fit",
            "observer",
            "controller",
            "certificate",
            "simulate",
            "report",
        ] {
            assert!(
                stdout.lines().any(|l| l.starts_with(stage)),
                "{case}: no '{stage}' line in\n{stdout}"
            );
        }
        let out = dir.path().join(case);
        let s = summary(&out);
        assert_eq!(s["certificate"]["verified"], true);
        assert!(s["certificate"]["eta"].as_f64().unwrap() > 0.0);
        assert!(s["observer"]["gamma"].as_f64().unwrap() > 0.0);
        for run in [
            "ftc_faults",
            "ftc_faultfree",
            "noftc_faults",
            "noftc_faultfree",
            "open_loop",
        ] {
            for metric in [
                "est_err_beta",
                "est_err_r",
                "fault_err_1",
                "dev_beta",
                "dev_r",
                "u",
            ] {
                assert!(
                    s["simulations"][run][metric]["rms"].is_number()
                        && s["simulations"][run][metric]["max"].is_number(),
                    "{case} {run}.{metric}"
                );
            }
        }
        // the HTML parses and has every section
        let html = std::fs::read_to_string(out.join("report.html")).unwrap();
        let dom = tl::parse(&html, tl::ParserOptions::default()).unwrap();
        for id in [
            "case",
            "fit",
            "structure",
            "observer",
            "controller",
            "certificate",
            "simulations",
            "errata",
        ] {
            assert!(
                dom.get_element_by_id(id).is_some(),
                "{case}: section '{id}' missing"
            );
        }
        assert!(
            dom.query_selector("svg").unwrap().count() >= 5,
            "{case}: figures not inlined"
        );
        // self-contained: no scripts, no external resources (the SVG xmlns is a name, not a fetch)
        assert!(
            !html.contains("<script")
                && !html.contains("src=\"http")
                && !html.contains("href=\"http")
                && !html.contains("<link")
        );
    }
    let paper = summary(&dir.path().join("vehicle-paper"));
    assert_eq!(paper["observer"]["structure"], "paper");
    assert!(paper["ftc_fault_invariance"][0].as_f64().unwrap() <= 1e-12);
    assert_eq!(paper["structure"]["estimate_uses_sensors"], false);
    let redundant = summary(&dir.path().join("vehicle-redundant"));
    assert_eq!(redundant["observer"]["structure"], "injection");
    let own = redundant["simulations"]["ftc_faults"]["est_err_r"]["rms"]
        .as_f64()
        .unwrap();
    let paper_structure = redundant["comparison"]["paper_structure"]["simulations"]["ftc_faults"]
        ["est_err_r"]["rms"]
        .as_f64()
        .unwrap();
    assert!(
        own < paper_structure,
        "injection {own} vs paper structure {paper_structure} on the same truth"
    );
}

#[test]
fn bad_inputs_exit_with_their_code_and_leave_the_previous_output_intact() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("report.html"), "the good report").unwrap();
    // a previous output of tsftc's own carries the marker
    std::fs::write(out.join(".tsftc-output"), "tsftc 0.1.0\n").unwrap();
    let cases = [
        (
            "typo.toml",
            "name = \"x\"\n[vehicle]\nmas = 1500.0\n",
            2,
            "mas",
        ),
        (
            "type.toml",
            "name = \"x\"\n[vehicle]\nmass = \"heavy\"\n",
            2,
            "mass",
        ),
        (
            "section.toml",
            "name = \"x\"\n[vehicles]\nmass = 1.0\n",
            2,
            "vehicles",
        ),
        (
            "nonfinite.toml",
            "name = \"x\"\n[vehicle]\nspeed = nan\n",
            2,
            "speed",
        ),
        (
            "infeasible.toml",
            "name = \"x\"\n[controller]\ndecay = 80.0\n",
            1,
            "hint",
        ),
    ];
    for (file, text, code, needle) in cases {
        std::fs::write(dir.path().join(file), text).unwrap();
        let o = tsftc(&["run", file, "--out", "out"], dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{file}: {err}");
        assert!(err.contains(needle), "{file}: '{err}' lacks '{needle}'");
        assert_eq!(
            std::fs::read_to_string(out.join("report.html")).unwrap(),
            "the good report",
            "{file} touched the old output"
        );
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 2);
    }
    // no staging directories are left behind
    assert_eq!(
        std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| e
                .as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.'))
            .count(),
        0
    );
}

#[test]
fn cases_lists_and_writes_embedded_cases() {
    let dir = tempfile::tempdir().unwrap();
    let o = tsftc(&["cases"], dir.path());
    let list = String::from_utf8_lossy(&o.stdout);
    assert!(list.contains("vehicle-paper") && list.contains("vehicle-redundant"));
    let o = tsftc(&["cases", "--write", "vehicle-redundant"], dir.path());
    assert!(o.status.success());
    let written = std::fs::read_to_string(dir.path().join("vehicle-redundant.toml")).unwrap();
    assert!(written.contains("redundant-gyro1"));
    // a TOML editor finds the case format's schema beside it, by the file's first line
    assert!(
        written.starts_with("#:schema ./tsftc-case.schema.json\n"),
        "{written}"
    );
    let schema = std::fs::read_to_string(dir.path().join("tsftc-case.schema.json")).unwrap();
    let printed = tsftc(&["cases", "--schema"], dir.path());
    assert_eq!(String::from_utf8_lossy(&printed.stdout), schema);
    assert!(schema.contains("\"additionalProperties\": false"));
    // a second case beside it leaves the schema file (maybe the user's) as it is
    std::fs::write(dir.path().join("tsftc-case.schema.json"), "mine").unwrap();
    let o = tsftc(&["cases", "--write", "vehicle-afs"], dir.path());
    assert!(o.status.success());
    assert_eq!(
        std::fs::read_to_string(dir.path().join("tsftc-case.schema.json")).unwrap(),
        "mine"
    );
    // every section a run uses is written out, with the values in force
    for section in [
        "[scenario]",
        "[simulation]",
        "[campaign]",
        "[campaign.pass]",
    ] {
        assert!(written.contains(section), "{section}:\n{written}");
    }
    // and runs as the embedded case does
    for (case, out) in [("vehicle-redundant", "e"), ("vehicle-redundant.toml", "w")] {
        let o = tsftc(&["campaign", case, "--runs", "3", "--out", out], dir.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(
        std::fs::read_to_string(dir.path().join("e/runs.csv")).unwrap(),
        std::fs::read_to_string(dir.path().join("w/runs.csv")).unwrap()
    );
    // the written file is itself a valid case
    assert!(
        tsftc(&["fit", "vehicle-redundant.toml", "--out", "f"], dir.path())
            .status
            .success()
    );
    assert_eq!(
        tsftc(&["cases", "--write", "vehicle-redundant"], dir.path())
            .status
            .code(),
        Some(2),
        "must not overwrite"
    );
    assert_eq!(
        tsftc(&["cases", "--write", "nope"], dir.path())
            .status
            .code(),
        Some(2)
    );
    // the refusal says how to write elsewhere
    let o = tsftc(&["cases", "--write", "vehicle-redundant"], dir.path());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--to PATH"));
}

#[test]
fn a_case_with_a_campaign_section_gets_the_campaign_in_its_report() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("c.toml"),
        "name = \"c\"\n[campaign]\nruns = 4\nseed = 3\n",
    )
    .unwrap();
    let o = tsftc(&["run", "c.toml", "--out", "c"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout)
        .lines()
        .any(|l| l.starts_with("campaign")));
    let out = dir.path().join("c");
    let s = summary(&out);
    assert_eq!(s["campaign"]["runs"], 4);
    for law in ["ftc_faults", "ftc_faultfree", "noftc_faults", "open_loop"] {
        assert!(s["campaign"]["pass_rate"][law].is_number(), "{law}");
    }
    // the stage line names every law's pass rate
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("open_loop") && stdout.contains("noftc"),
        "{stdout}"
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let dom = tl::parse(&html, tl::ParserOptions::default()).unwrap();
    assert!(dom.get_element_by_id("campaign").is_some());
    assert_eq!(
        std::fs::read_to_string(out.join("campaign-runs.csv"))
            .unwrap()
            .lines()
            .count(),
        5
    );
    // vehicle-redundant carries no [campaign] section: its report has none; the paper case
    // carries one, so its report shows how its minimal-gain design fares (issue 13 item 7)
    let o = tsftc(&["run", "vehicle-redundant", "--out", "r"], dir.path());
    assert!(o.status.success());
    assert!(summary(&dir.path().join("r"))["campaign"].is_null());
    assert!(summary(&dir.path().join("r"))["pass_rate"].is_null());
}

#[test]
fn out_never_replaces_a_users_directory_or_file() {
    let dir = tempfile::tempdir().unwrap();
    let thesis = dir.path().join("thesis");
    std::fs::create_dir_all(thesis.join("sub")).unwrap();
    std::fs::write(thesis.join("thesis.tex"), "mine").unwrap();
    std::fs::write(thesis.join("sub/data.csv"), "1,2").unwrap();
    std::fs::write(dir.path().join("notes.txt"), "mine too").unwrap();
    for args in [
        vec!["run", "--out", "thesis"],
        vec!["fit", "--out", "thesis"],
        vec!["run", "--out", "notes.txt"],
        vec!["run", "--out", "notes.txt", "--force"],
        vec!["design", "--out", "notes.txt", "--force"],
    ] {
        let o = tsftc(&args, dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        let named = if args[2] == "thesis" {
            "thesis"
        } else {
            "notes.txt"
        };
        assert!(
            err.contains(named),
            "{args:?}: '{err}' does not name the path"
        );
    }
    assert_eq!(
        std::fs::read_to_string(thesis.join("thesis.tex")).unwrap(),
        "mine"
    );
    assert_eq!(
        std::fs::read_to_string(thesis.join("sub/data.csv")).unwrap(),
        "1,2"
    );
    assert_eq!(std::fs::read_dir(&thesis).unwrap().count(), 2);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("notes.txt")).unwrap(),
        "mine too"
    );
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        2,
        "nothing was added beside them"
    );
}

#[test]
fn the_headline_is_not_green_while_a_shown_run_spins() {
    let dir = tempfile::tempdir().unwrap();
    // a heavier car at 25 m/s: the design verifies, and every law spins on the paper's scenario
    std::fs::write(
        dir.path().join("heavy.toml"),
        "name = \"heavy\"\n[vehicle]\nmass = 1800.0\nspeed = 25.0\n",
    )
    .unwrap();
    // the report is written, and the run exits 1: its FTC runs fail the case's own criteria
    let o = tsftc(&["run", "heavy.toml", "--out", "heavy"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("fail the case's pass criteria") && err.contains("ftc_faults: max_beta"),
        "{err}"
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("VERDICT (red)") && stdout.contains("controller: K = "),
        "{stdout}"
    );
    let s = summary(&dir.path().join("heavy"));
    assert!(!s["failed_criteria"]["ftc_faults"]
        .as_array()
        .unwrap()
        .is_empty());
    assert_eq!(s["certificate"]["verified"], true);
    assert_eq!(s["headline"]["green"], false, "{}", s["headline"]);
    let text = s["headline"]["text"].as_str().unwrap();
    assert!(
        text.contains("spins") && text.contains("verified on the T–S model at the design's"),
        "{text}"
    );
    let flagged = s["flagged"]["ftc_faults"].as_array().unwrap();
    assert!(flagged
        .iter()
        .any(|f| f.as_str().unwrap().contains("validity domain")));
    let physics = &s["simulations"]["ftc_faults"]["physics"];
    assert!(physics["max_beta"].as_f64().unwrap() > 0.5 && physics["spins"] == true);
    let html = std::fs::read_to_string(dir.path().join("heavy/report.html")).unwrap();
    let dom = tl::parse(&html, tl::ParserOptions::default()).unwrap();
    let first_verdict = dom
        .query_selector("p.bad")
        .and_then(|mut q| q.next())
        .and_then(|h| h.get(dom.parser()))
        .map(|n| n.inner_text(dom.parser()).to_string())
        .unwrap_or_default();
    assert!(first_verdict.contains("spins"), "{first_verdict}");
    assert!(
        !html.contains("class=\"ok\""),
        "a green verdict in a spinning report"
    );
    // the embedded paper case holds on its own scenario (nothing flagged), but its campaign
    // shows the car spinning with FTC on sampled roads: not green either, and it says why
    let o = tsftc(&["run", "--out", "p"], dir.path());
    assert!(o.status.success());
    let s = summary(&dir.path().join("p"));
    assert!(s["flagged"].as_object().unwrap().is_empty());
    assert_eq!(s["headline"]["green"], false, "{}", s["headline"]);
    let text = s["headline"]["text"].as_str().unwrap();
    assert!(text.contains("campaign runs"), "{text}");
    let html = std::fs::read_to_string(dir.path().join("p/report.html")).unwrap();
    assert!(
        html.contains("tsftc run vehicle-afs"),
        "the paper report points to the remedy"
    );
}

/// `campaign` then `run` on the same case in the default place (issue 36 item 10): the campaign
/// creates `tsftc-out/<case>/` on its way to `campaign/` and marks it as tsftc's, so the run
/// may replace it; a directory of the user's there is still refused.
#[test]
fn run_after_campaign_replaces_the_output_tsftc_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let o = tsftc(
        &["campaign", "vehicle-redundant", "--runs", "2"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let case_dir = dir.path().join("tsftc-out/vehicle-redundant");
    assert!(case_dir.join(".tsftc-output").is_file());
    assert!(case_dir.join("campaign/.tsftc-output").is_file());
    let o = tsftc(&["run", "vehicle-redundant"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(case_dir.join("report.html").is_file());
    // a user's own directory on the way is not claimed
    let mine = dir.path().join("tsftc-out/vehicle-paper");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "mine").unwrap();
    let o = tsftc(&["campaign", "--runs", "1"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!mine.join(".tsftc-output").exists());
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "mine"
    );
    let o = tsftc(&["run"], dir.path());
    assert_eq!(
        o.status.code(),
        Some(2),
        "a user's directory is not replaced"
    );
}
