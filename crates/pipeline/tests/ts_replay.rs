//! `tsftc simulate --replay N`: the replayed run is the campaign's run N (its record field by
//! field, whatever the run count and the threads), and the replay's traces give that record
//! (the final ratio and the pass recomputed here from the traces and the scaled x0) — for a
//! `[ts]` case and the vehicle alike, through the one `campaign::run_one`.

use pipeline::case::Case;
use pipeline::law::LoopRun;

#[test]
fn a_replayed_ts_run_is_the_campaigns_run_and_its_traces_give_its_record() {
    let case = Case::load(Some("pendulum-sector")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    let front = d.plant.as_ts().unwrap();
    let seed = 7;
    let c = pipeline::campaign::run_campaign(&case, &d, 6, seed, (0, 1), 2, &pipeline::Silent)
        .unwrap()
        .result;
    let settle = front.campaign_settings().settle;
    for index in [0usize, 5] {
        let r = pipeline::campaign::replay(&case, &d, index, Some(seed)).unwrap();
        let row = &c.records[index];
        assert_eq!(r.seed, seed);
        assert_eq!(
            serde_json::to_value(&r.record).unwrap(),
            serde_json::to_value(row).unwrap(),
            "run {index}"
        );
        assert_eq!(
            r.traces.len(),
            LoopRun::CAMPAIGN.len(),
            "every loop simulated"
        );
        let x0_scale = row.params[1];
        let x0_max = case
            .scenario()
            .x0
            .iter()
            .map(|v| (v * x0_scale).abs())
            .fold(0.0, f64::max);
        for (law, trace) in &r.traces {
            let last = front
                .section
                .states
                .iter()
                .map(|st| trace.column(&st.column()).last().unwrap().abs())
                .fold(0.0, f64::max);
            let ratio = last / x0_max;
            let metrics = &row.loops[law].metrics;
            assert!(
                (ratio - metrics["final_ratio"]).abs() <= 1e-12 * ratio.max(1.0),
                "run {index}, {law}: {ratio} against {}",
                metrics["final_ratio"]
            );
            assert_eq!(
                row.loops[law].pass,
                metrics["leaves_domain"] == 0.0 && ratio <= settle,
                "run {index}, {law}"
            );
        }
    }
    // a replay of the first run with the case's own seed is another run: the seed matters
    let other = pipeline::campaign::replay(&case, &d, 0, None).unwrap();
    assert_ne!(other.seed, seed);
    assert_ne!(other.record.params[1], c.records[0].params[1]);
}
