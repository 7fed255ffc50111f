//! The tsftc pipeline as a library: **case → plant front end → design → law → simulate →
//! campaign / replay → report**, one flow for every plant and law, for the command line, for
//! Rust programs that embed tsftc, and for the Python package. Nothing here prints or exits;
//! files are written only by [`output`].
//!
//! Two seams hold what differs between cases (docs/ARCHITECTURE.md): the plant ([`plant`]: the
//! vehicle, a `[ts]` model) and the law ([`law`]: FTC, no FTC, u = 0, with one observer in the
//! continuous loop or on the bank of observers in the sampled loop). Modules in data-flow order;
//! each uses only the ones before it: [`json_float`] → [`case`] → [`label`] → [`matrices`] (raw
//! matrices: analyse, synthesise, sweep) → [`design`] (the stages every plant shares, design.json,
//! `verify`) → [`plant`] → [`law`] → [`simulate`] → [`campaign`] (and replay) → [`report`] (the
//! report's content) → [`run`] (every stage) → [`output`] (files) → [`mod@bench`].
//!
//! ```
//! let case = pipeline::case::Case::load(Some("vehicle-paper"))?;
//! let designed = pipeline::law::design_case(&case)?;
//! assert!(designed.design.certificate.verified);
//! # Ok::<(), pipeline::Error>(())
//! ```

#![warn(missing_docs, clippy::missing_errors_doc)]

pub mod bench;
pub mod campaign;
pub mod case;
pub mod design;
mod error;
pub mod json_float;
pub mod label;
pub mod law;
pub mod matrices;
pub mod output;
pub mod plant;
pub mod report;
pub mod run;
pub mod simulate;

pub use error::Error;

/// Hooks through which a caller shows progress; the pipeline itself prints nothing.
/// Every method has an empty default, so `&Silent` shows nothing.
pub trait Progress: Sync {
    /// A stage finished: its name, its headline figure and its seconds.
    fn stage(&self, _name: &str, _figure: &str, _seconds: f64) {}
    /// A campaign starts `_runs` runs.
    fn campaign_start(&self, _runs: usize) {}
    /// One campaign run finished (called from worker threads).
    fn campaign_run_done(&self) {}
    /// The campaign finished.
    fn campaign_end(&self) {}
}

/// Progress that shows nothing.
pub struct Silent;

impl Progress for Silent {}
