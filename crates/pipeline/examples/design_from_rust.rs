//! tsftc embedded in a Rust program: a case built in code (the redundant-gyro vehicle, made
//! heavier and faster), then design, verification and simulation through the `pipeline`
//! library, with nothing printed by the library and nothing written to disk.
//!
//! Run with `cargo run -p pipeline --example design_from_rust`.

use pipeline::case::Case;
use pipeline::{design, law, simulate};

fn main() -> Result<(), pipeline::Error> {
    // Start from an embedded case and change it in code; `validated` checks it as a case file
    // is checked (a bad value is an `Error::Input` naming the section and key).
    let mut case = Case::load(Some("vehicle-redundant"))?;
    case.name = "heavier-car".into();
    case.vehicle.mass = 1600.0;
    case.vehicle.speed = 22.0;
    let case = case.validated("design_from_rust")?;

    // The plant's front end (the tyre fit) → observer → controller → certificates.
    let designed = law::design_case(&case)?;
    let d = &designed.design;
    println!(
        "observer γ = {:.4}; gains {:?}; FTC certificate η = {:.4} ({})",
        d.observer.gamma,
        d.controller
            .k
            .iter()
            .map(|k| k.as_slice().to_vec())
            .collect::<Vec<_>>(),
        d.certificate.ftc.eta,
        if d.certificate.ftc.verified {
            "verified on the T–S model"
        } else {
            "NOT verified"
        }
    );

    // The stored design verifies again from its own data alone.
    let again = design::verify(d)?;
    assert_eq!(again.verified, d.certificate.ftc.verified);

    // The case's scenario on the nonlinear vehicle: FTC / no FTC, with / without faults, u = 0.
    let sim = simulate::simulate(&case, &designed)?;
    for (run, summary) in &sim.runs {
        if let Some(dev) = summary.metrics.get("dev_beta") {
            println!("{run:<16} max |β − β_faultfree| = {:.3e} rad", dev.max);
        }
    }
    Ok(())
}
