//! The report's headline: its colour and first sentence follow the FTC verdict of the loop that
//! runs (its certificate, the controller's authority, what the FTC runs did to the plant); what
//! the loops without FTC did is stated after it as the comparison it is (a spin without FTC is
//! the evidence that FTC matters, not a fault of the design). Every certificate statement names
//! the loop it covers and where it holds.

use crate::campaign::ShardFile;
use crate::case::Case;
use crate::law::{Designed, Law, LoopRun};
use crate::simulate::SimOutcome;

/// The headline.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Headline {
    /// Green: the loop that runs is certified, its gain has authority, and no FTC run (nominal or
    /// in the campaign) loses the plant or leaves the validity domain.
    pub green: bool,
    /// The headline's text.
    pub text: String,
    /// Notes below it (loops without FTC that leave the validity domain).
    pub notes: Vec<String>,
}

/// Whether the loop that runs is certified, with its statement.
fn certified_loop(designed: &Designed) -> (bool, Option<String>) {
    let d = &designed.design;
    match &d.bank {
        None => (d.certificate.verified, None),
        Some(bank) if bank.dwell_certified => (
            true,
            Some(format!(
                "the bank's switched loop is certified over the operating range with the dwell time {:.2} s (METHOD.md §10c)",
                bank.dwell.dwell
            )),
        ),
        Some(bank) => (
            false,
            Some(format!(
                "the loop that runs — the bank's switched loop — is NOT certified over the operating range: {}; the controller's certificate (η = {:.4}) covers the loop on the case's single observer, which does not run here",
                bank.switching_error.clone().unwrap_or_else(|| "some mode has no common Lyapunov function over its vertices with the mismatch channels (see the bank section)".into()),
                d.certificate.ftc.eta
            )),
        ),
    }
}

/// Where the certificate holds, in words (METHOD.md §8): the range, the input budget or the
/// validity domain.
fn scope(case: &Case, designed: &Designed) -> String {
    let d = &designed.design;
    if designed.plant.as_ts().is_some() {
        return "for trajectories that stay inside the premises' validity domains (no input budget computed)".to_string();
    }
    let range = match &d.operating_range {
        Some(r) => format!(
            "over U ∈ [{}, {}] m/s and μ ∈ [{}, {}]",
            r.speed[0], r.speed[1], r.mu_peak[0], r.mu_peak[1]
        ),
        None => "at the design's speed and friction".to_string(),
    };
    let _ = case;
    match &d.certified_budget {
        Some(b) if b.amplitude.verified => format!(
            "{range} for |δ_d| ≤ {:.4} rad and |d| ≤ {:.3} {} ({:.0} % of the scenario's inputs; see the budget)",
            b.steer_rad,
            b.disturbance,
            b.disturbance_unit,
            100.0 * b.scale_of_nominal
        ),
        Some(_) => format!("{range}, with no certified input budget"),
        None => format!(
            "{range}, for trajectories that stay inside its validity domain (no input budget computed)"
        ),
    }
}

/// The headline of a run: see the module's doc.
pub fn headline(
    case: &Case,
    designed: &Designed,
    sim: &SimOutcome,
    campaign: Option<&ShardFile>,
) -> Headline {
    let d = &designed.design;
    let (verified, loop_statement) = certified_loop(designed);
    let authority = crate::design::loop_authority(d);
    let mut problems = Vec::new();
    let mut comparison = Vec::new();
    let mut notes = Vec::new();
    if authority.negligible {
        problems.push(crate::design::authority_line(&authority));
    }
    for run in LoopRun::NOMINAL {
        let Some(r) = sim.runs.get(run.name()) else {
            continue;
        };
        let ftc = run.law == Law::Ftc;
        for flag in r.physics.flags() {
            let line = format!("run {} {flag}", run.name());
            match (ftc, r.physics.lost()) {
                (true, _) => problems.push(line),
                (false, true) => comparison.push(line),
                (false, false) => notes.push(format!(
                    "{line}: the certificate says nothing about that stretch"
                )),
            }
        }
    }
    if let Some(c) = campaign {
        let spins = c
            .records
            .iter()
            .filter(|r| {
                r.metric(LoopRun::FTC_FAULTS, "max_beta") > crate::plant::vehicle::SPIN_BETA
            })
            .count();
        if spins > 0 {
            problems.push(format!(
                "with FTC the car spins in {spins} of {} campaign runs",
                c.records.len()
            ));
        }
    }
    let green = verified && problems.is_empty();
    let covered = loop_statement.unwrap_or_else(|| {
        format!(
            "The FTC closed loop ({}) is verified on the T–S model {} (η = {:.4}, common P over {} vertices)",
            designed.ftc_loop(),
            scope(case, designed),
            d.certificate.ftc.eta,
            d.certificate.ftc.vertices
        )
    });
    let mut text = if !verified {
        match &d.bank {
            Some(_) => format!("FTC: {covered}."),
            None => format!(
                "The FTC closed loop ({}) is NOT verified by the certificate.",
                designed.ftc_loop()
            ),
        }
    } else if problems.is_empty() {
        format!("{covered}; the FTC runs stay inside the validity domain and hold the plant.")
    } else {
        format!("{covered} — but {}.", problems.join("; "))
    };
    if verified && d.bank.is_some() && problems.is_empty() {
        text = format!(
            "FTC: {covered}; the FTC runs stay inside the validity domain and hold the plant."
        );
    }
    if !verified && !problems.is_empty() {
        text += &format!(" Besides: {}.", problems.join("; "));
    }
    if !comparison.is_empty() && problems.is_empty() {
        text += &format!(
            " For comparison, without FTC: {} — what the fault-tolerant law prevents.",
            comparison.join("; ")
        );
    } else if !comparison.is_empty() {
        text += &format!(" Without FTC as well: {}.", comparison.join("; "));
    }
    Headline { green, text, notes }
}
