//! Figures, the HTML report and atomic output. Knows plots, pages and files, nothing of vehicles
//! or LMIs: callers hand it plain series and a [`document::Document`].

#![warn(missing_docs)]

pub mod document;
mod figure;
mod output;
mod schema_doc;

pub use document::{matrix_text, Block, Document, Section, Verdict};
pub use figure::{
    render_png, render_png_atomic, render_svg, tick_label, Figure, LineStyle, Panel, Series,
};
pub use output::{
    check_ownership, prepare_dir, replace_dir_atomically, write_atomic, Overwrite, ReportError,
    MARKER,
};
pub use schema_doc::schema_reference;
