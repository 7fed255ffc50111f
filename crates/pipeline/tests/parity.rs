//! Parity of every embedded case through the one pipeline (issue 31 item 3): each is designed,
//! simulated, campaigned (20 runs) and reported by the same functions; a replay of a failing
//! and of a passing campaign row reproduces the row, every loop's metrics included (the bank's
//! loops too); every campaign summary, run summary and report page has the same structure.

use pipeline::case::{embedded, Case};
use pipeline::law::LoopRun;
use std::collections::BTreeSet;

fn keys(v: &serde_json::Value) -> BTreeSet<String> {
    v.as_object().unwrap().keys().cloned().collect()
}

#[test]
fn every_embedded_case_runs_campaigns_replays_and_reports_through_the_one_pipeline() {
    let mut campaign_keys: Option<BTreeSet<String>> = None;
    let mut summary_keys: Option<BTreeSet<String>> = None;
    let mut common_sections: Option<BTreeSet<String>> = None;
    for (name, _) in embedded() {
        let case = Case::load(Some(name)).unwrap();
        let designed = pipeline::law::design_case(&case).unwrap();
        let sim = pipeline::simulate::simulate(&case, &designed).unwrap();
        // every nominal loop simulated, each trace with the columns of its signals
        assert_eq!(sim.traces.len(), LoopRun::NOMINAL.len(), "{name}");
        for (run, trace) in &sim.traces {
            for col in sim
                .signals
                .states
                .iter()
                .chain(&sim.signals.faults)
                .chain(&sim.signals.inputs)
            {
                assert!(trace.col(col).is_some(), "{name} {run}: no column {col}");
            }
        }
        let seed = pipeline::campaign::plan(&case, &designed.plant).seed;
        let c = pipeline::campaign::run_campaign(
            &case,
            &designed,
            20,
            seed,
            (0, 1),
            0,
            &pipeline::Silent,
        )
        .unwrap();
        let f = &c.result;
        assert_eq!(f.records.len(), 20, "{name}");
        // a failing row and a passing one (FTC with faults), each replayed: the same record
        let failing = f
            .records
            .iter()
            .find(|r| LoopRun::CAMPAIGN.iter().any(|&l| !r.passed(l)));
        let passing = f.records.iter().find(|r| r.passed(LoopRun::FTC_FAULTS));
        assert!(passing.is_some(), "{name}: no FTC run passes");
        for row in failing.into_iter().chain(passing) {
            let replay =
                pipeline::campaign::replay(&case, &designed, row.index, Some(seed)).unwrap();
            assert_eq!(&replay.record, row, "{name}: replay of run {}", row.index);
            assert_eq!(replay.record.loops.len(), LoopRun::CAMPAIGN.len());
            // its traces are the loops of the row, each with the row's metrics
            assert_eq!(replay.traces.len(), LoopRun::CAMPAIGN.len(), "{name}");
            let reference = replay
                .traces
                .iter()
                .find(|(n, _)| n == LoopRun::FTC_FAULTFREE.name())
                .map(|(_, t)| t);
            for (loop_name, trace) in &replay.traces {
                let m = designed.plant.campaign_metrics(&case, trace, reference);
                assert_eq!(
                    m, row.loops[loop_name].metrics,
                    "{name} run {} {loop_name}",
                    row.index
                );
            }
            assert_eq!(
                replay.record.diagnosis.is_some(),
                case.bank.is_some(),
                "{name}: a bank's row carries its diagnosis"
            );
        }
        // the campaign summary: the same top-level keys for every case
        let s = pipeline::campaign::summary(f);
        let k = keys(&s);
        match &campaign_keys {
            None => campaign_keys = Some(k),
            Some(first) => assert_eq!(&k, first, "{name}: campaign summary keys"),
        }
        for l in LoopRun::CAMPAIGN {
            assert!(
                s["pass_rate"][l.name()].is_number(),
                "{name}: pass rate {}",
                l.name()
            );
        }
        assert_eq!(s["diagnosis"].is_null(), case.bank.is_none(), "{name}");
        // runs.csv: a column per loop and metric, a row per run
        let csv = pipeline::campaign::runs_csv(f);
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        for l in &f.settings.loops {
            for m in &f.settings.metric_names {
                assert!(
                    header.contains(&format!("{l}_{m}").as_str()),
                    "{name}: {l}_{m}"
                );
            }
        }
        assert!(csv
            .lines()
            .skip(1)
            .all(|line| line.split(',').count() == header.len()));
        // the run's summary and report: the same keys and the same page structure
        let p = pipeline::run::Pipeline {
            designed,
            sim,
            comparison: None,
            campaign: Some(c),
        };
        let summary = serde_json::to_value(pipeline::run::summary(&case, &p)).unwrap();
        let k = keys(&summary);
        match &summary_keys {
            None => summary_keys = Some(k),
            Some(first) => assert_eq!(&k, first, "{name}: run summary keys"),
        }
        let doc = pipeline::report::document(
            &case,
            &p.designed,
            &p.sim,
            None,
            p.campaign.as_ref().map(|c| (&c.result, c.seconds)),
        );
        let sections: BTreeSet<String> = doc.sections.iter().map(|s| s.id.clone()).collect();
        for id in [
            "structure",
            "observer",
            "controller",
            "certificate",
            "budget",
            "simulations",
            "campaign",
        ] {
            assert!(sections.contains(id), "{name}: no section {id}");
        }
        assert_eq!(sections.contains("bank"), case.bank.is_some(), "{name}");
        common_sections = Some(match common_sections {
            None => sections,
            Some(c) => c.intersection(&sections).cloned().collect(),
        });
        // every figure the page shows is one the run renders
        let names: BTreeSet<String> = pipeline::run::figures(&p)
            .into_iter()
            .map(|f| f.name)
            .collect();
        for shown in doc.figure_names() {
            assert!(
                names.contains(&shown),
                "{name}: figure {shown} not rendered"
            );
        }
    }
    eprintln!("sections of every case: {common_sections:?}");
}
