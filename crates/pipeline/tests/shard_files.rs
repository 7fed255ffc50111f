//! Shard files are read back exactly: a loop whose simulation failed has every metric ∞ (JSON
//! has no infinity; serde_json's own `null` would not read back as an f64, so such a shard
//! could not be merged), and f64 values survive to the bit — for the vehicle's campaign and a
//! `[ts]` case's alike (one record type).

use pipeline::campaign;
use pipeline::case::Case;

#[test]
fn a_shard_with_a_failed_run_is_read_back_and_merged() {
    for name in ["vehicle-redundant", "pendulum-ts"] {
        let case = Case::load(Some(name)).unwrap();
        let d = pipeline::law::design_case(&case).unwrap();
        let shard = |k: usize| {
            campaign::run_campaign(&case, &d, 4, 3, (k, 2), 1, &pipeline::Silent)
                .unwrap()
                .result
        };
        let (mut a, b) = (shard(0), shard(1));
        // what run_one records for a loop whose simulation failed
        let failed = d.plant.failed_metrics();
        a.records[0].loops.get_mut("ftc_faults").unwrap().metrics = failed.clone();
        a.records[0].ftc_severity = f64::INFINITY;
        a.records[1].loops.get_mut("noftc_faults").unwrap().metrics = failed.clone();
        let dir = tempfile::tempdir().unwrap();
        for s in [&a, &b] {
            pipeline::output::write_shard(dir.path(), s).unwrap();
        }
        let text = std::fs::read_to_string(dir.path().join("shard-0-of-2.json")).unwrap();
        let metric = failed.keys().next().unwrap();
        assert!(text.contains(&format!(r#""{metric}": "inf""#)), "{text}");
        assert!(text.contains(r#""ftc_severity": "inf""#), "{text}");
        let read = campaign::read_shards(&[dir.path().to_path_buf()]).unwrap();
        assert_eq!(
            read,
            vec![a.clone(), b.clone()],
            "{name}: read back to the bit"
        );
        let merged = campaign::merge(read).unwrap();
        assert_eq!(merged.records[0].loops["ftc_faults"].metrics, failed);
        assert_eq!(merged.records[0].ftc_severity, f64::INFINITY);
        assert_eq!(merged, campaign::merge(vec![a.clone(), b]).unwrap());
        // a shard of another campaign (another seed) does not merge
        let other = campaign::run_campaign(&case, &d, 4, 4, (1, 2), 1, &pipeline::Silent)
            .unwrap()
            .result;
        let e = campaign::merge(vec![a, other]).unwrap_err();
        assert!(
            e.is_bad_input() && e.to_string().contains("another campaign"),
            "{e}"
        );
    }
}
