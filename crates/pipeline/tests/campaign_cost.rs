//! A campaign run records what it cost in right-hand-side evaluations, and held noise costs what
//! its holds force: each 1 ms hold of the noise window is at least one 4-stage step in each of
//! the three loops the faults reach (they reach u = 0's observer too), so a noise run cannot be
//! as cheap as the others — the bound `tsftc bench` reports as `campaign_floor_runs_per_s`.

use pipeline::campaign::{self, RunRecord};
use pipeline::case::campaign::FaultKind;
use pipeline::case::Case;

#[test]
fn a_run_counts_its_evaluations_and_each_noise_hold_costs_four_in_three_loops() {
    let case = Case::load(Some("vehicle-redundant")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    let run = |i: usize| campaign::run_one(&case, &d, i, case.campaign.seed, true).unwrap();
    let find = |kind: FaultKind| -> (RunRecord, usize) {
        (0..200)
            .map(&run)
            .find(|(r, _)| r.fault == kind)
            .map(|(r, traces)| {
                let sum = traces.iter().map(|(_, t)| t.stats.rhs_evaluations).sum();
                (r, sum)
            })
            .unwrap_or_else(|| panic!("no {kind:?} run among the first 200"))
    };
    let (noise, noise_sum) = find(FaultKind::Noise);
    let (bias, bias_sum) = find(FaultKind::Bias);
    assert_eq!(
        noise.rhs_evaluations, noise_sum,
        "the record sums its loops"
    );
    assert_eq!(bias.rhs_evaluations, bias_sum, "the record sums its loops");
    let param = |name: &str| {
        let k = pipeline::plant::vehicle::PARAM_NAMES
            .iter()
            .position(|&p| p == name)
            .unwrap();
        noise.params[k]
    };
    let (onset, duration) = (param("fault_onset"), param("fault_duration"));
    let window = (onset + duration).min(case.scenario().duration) - onset;
    let hold = case.scenario().step;
    let holds = (window / hold).floor() - 1.0;
    let least = 3.0 * 4.0 * holds;
    assert!(
        noise.rhs_evaluations as f64 >= least,
        "{} evaluations for {holds} holds in three loops (at least {least})",
        noise.rhs_evaluations
    );
    // a bias is constant over its window: the adaptive steps cross it at their own length
    assert!(
        bias.rhs_evaluations < noise.rhs_evaluations / 3,
        "bias {} against noise {}",
        bias.rhs_evaluations,
        noise.rhs_evaluations
    );
}
