//! The tsftc pipeline as a library: **case → fit → design → verify → simulate → campaign →
//! report content**, for the command line, for Rust programs that embed tsftc, and for the
//! Python package. Nothing here prints or exits; files are written only by [`output`].
//!
//! Modules in data-flow order; each uses only the ones before it:
//! [`json_float`] (infinities in result files read back) → [`case`] (the case file and its sections) → [`label`] (names for people) → [`model_file`] (raw matrices) → [`analyze`] →
//! [`synth`] (synthesis on raw matrices) → [`fit`] (tyre fit, T–S model) → [`design`]
//! (observer, controller, certificates; `verify`) → [`simulate`] → [`campaign`] → [`esc`] (the
//! ESC cluster's bank in the loop) → [`run`] (the whole pipeline and the report's content) →
//! [`ts_case`] (a T–S model of one's own, `[ts]`: its front end, simulation, campaign and report,
//! on the shared design stages) → [`output`] (files) → [`mod@bench`] → [`sweep`]
//! (feasibility-region maps over a model template).
//!
//! ```
//! let case = pipeline::case::Case::load(Some("vehicle-paper"))?;
//! let outcome = pipeline::design::run_design(&case)?;
//! assert!(outcome.design.certificate.verified);
//! # Ok::<(), pipeline::Error>(())
//! ```

#![warn(missing_docs, clippy::missing_errors_doc)]

pub mod analyze;
pub mod bench;
pub mod campaign;
pub mod case;
pub mod design;
mod error;
pub mod esc;
pub mod fit;
pub mod json_float;
pub mod label;
pub mod model_file;
pub mod output;
pub mod run;
pub mod simulate;
pub mod sweep;
pub mod synth;
pub mod ts_case;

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
