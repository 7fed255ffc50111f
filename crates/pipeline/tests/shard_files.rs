//! Shard files are read back exactly: a run whose simulation failed has every metric ∞ (JSON
//! has no infinity; serde_json's own `null` would not read back as an f64, so such a shard
//! could not be merged), and f64 values survive to the bit.

use pipeline::campaign;
use pipeline::case::Case;
use pipeline::ts_case::{self, CampaignShards};

#[test]
fn a_vehicle_shard_with_a_failed_run_is_read_back_and_merged() {
    let case = Case::load(Some("vehicle-redundant")).unwrap();
    let d = pipeline::design::run_design(&case).unwrap();
    let shard = |k: usize| {
        campaign::run_campaign(
            &case,
            &d.design,
            &d.fit.vehicle,
            &d.fit.ts.fitted,
            4,
            3,
            (k, 2),
            &pipeline::Silent,
        )
        .unwrap()
    };
    let (mut a, b) = (shard(0), shard(1));
    // what run_one records for a law whose simulation failed
    a.records[0].ftc = campaign::failed_metrics();
    a.records[0].ftc_severity = f64::INFINITY;
    a.records[1].noftc = campaign::failed_metrics();
    let dir = tempfile::tempdir().unwrap();
    for s in [&a, &b] {
        pipeline::output::write_shard(dir.path(), s).unwrap();
    }
    let text = std::fs::read_to_string(dir.path().join("shard-0-of-2.json")).unwrap();
    assert!(text.contains(r#""max_beta": "inf""#), "{text}");
    assert!(text.contains(r#""ftc_severity": "inf""#), "{text}");
    let CampaignShards::Vehicle(read) =
        ts_case::read_campaign_shards(&[dir.path().to_path_buf()]).unwrap()
    else {
        panic!("vehicle shards read as [ts] shards");
    };
    assert_eq!(read, vec![a.clone(), b.clone()], "read back to the bit");
    let merged = campaign::merge(read).unwrap();
    assert_eq!(merged.records[0].ftc, campaign::failed_metrics());
    assert_eq!(merged.records[0].ftc_severity, f64::INFINITY);
    assert_eq!(merged, campaign::merge(vec![a, b]).unwrap());
}
