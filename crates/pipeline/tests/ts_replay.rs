//! `tsftc simulate --replay N` on a `[ts]` case: the replayed run is the campaign's run N (its
//! record field by field, whatever the run count and the threads), and the replay's traces give
//! that record (final ratio and pass recomputed here from the traces and the scaled x0).

use pipeline::case::Case;
use pipeline::ts_case::{self, CAMPAIGN_LAWS};

#[test]
fn a_replayed_ts_run_is_the_campaigns_run_and_its_traces_give_its_record() {
    let case = Case::load(Some("pendulum-sector")).unwrap();
    let outcome = ts_case::run_ts_design(&case).unwrap();
    let (d, front) = (&outcome, &outcome.front);
    let seed = 7;
    let c = ts_case::run_ts_campaign(
        &case,
        &d.design,
        front,
        Some(6),
        Some(seed),
        (0, 1),
        2,
        &pipeline::Silent,
    )
    .unwrap();
    let settle = c.settings.settle;
    for index in [0usize, 5] {
        let r = ts_case::replay_ts_run(&case, &d.design, front, index, Some(seed)).unwrap();
        let row = &c.records[index];
        assert_eq!(r.seed, seed);
        assert_eq!(
            serde_json::to_value(&r.record).unwrap(),
            serde_json::to_value(row).unwrap(),
            "run {index}"
        );
        assert_eq!(r.traces.len(), CAMPAIGN_LAWS.len(), "every law simulated");
        let x0_max = case
            .scenario()
            .x0
            .iter()
            .map(|v| (v * row.x0_scale).abs())
            .fold(0.0, f64::max);
        for (law, trace) in &r.traces {
            let last = front
                .section
                .states
                .iter()
                .map(|st| trace.column(&st.column()).last().unwrap().abs())
                .fold(0.0, f64::max);
            let ratio = last / x0_max;
            assert!(
                (ratio - row.final_ratio[law]).abs() <= 1e-12 * ratio.max(1.0),
                "run {index}, {law}: {ratio} against {}",
                row.final_ratio[law]
            );
            assert_eq!(
                row.pass[law],
                !row.leaves_domain[law] && ratio <= settle,
                "run {index}, {law}"
            );
        }
    }
    // a replay of the first run with the case's own seed is another run: the seed matters
    let other = ts_case::replay_ts_run(&case, &d.design, front, 0, None).unwrap();
    assert_ne!(other.seed, seed);
    assert_ne!(other.record.x0_scale, c.records[0].x0_scale);
}
