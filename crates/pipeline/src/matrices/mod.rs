//! The side entrance for raw matrices: a MODEL.json of vertex matrices ([`model_file`]) analysed
//! ([`analyze`]), given an observer or a controller ([`synth`]), or swept over a parameter grid
//! ([`sweep`]). No plant front end, no simulation: what a researcher checks on a model of their
//! own before writing a case.

pub mod analyze;
pub mod model_file;
pub mod sweep;
pub mod synth;
