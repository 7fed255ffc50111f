//! The JSON Schema of a case file, generated from the case's Rust types (`schemars`, JSON Schema
//! draft 7, the draft TOML editors read: taplo and Even Better TOML complete and check keys
//! against it). The types are the ones the file is read into, so the schema cannot drift from
//! what `tsftc` accepts: unknown keys are refused by both (`deny_unknown_fields` is
//! `additionalProperties: false`). Value checks the schema cannot express (a positive mass, a
//! matrix's shape) are still the case reader's, with errors naming the key.

use super::Case;

/// The file name a written case refers to with its `#:schema` directive.
pub const SCHEMA_FILE: &str = "tsftc-case.schema.json";

/// The directive that points a TOML editor at the schema beside the case.
pub fn directive() -> String {
    format!("#:schema ./{SCHEMA_FILE}")
}

/// The schema of a case file.
pub fn schema() -> serde_json::Value {
    let generator = schemars::generate::SchemaSettings::draft07()
        .for_deserialize()
        .into_generator();
    let mut schema = generator.into_root_schema_for::<Case>();
    schema.insert("title".into(), "tsftc case file".into());
    schema.insert(
        "description".into(),
        "One TOML file holds everything a run needs: the vehicle's [vehicle], [tyre], [fit], [model] (or a T–S model of one's own in [ts]), the observer, the controller, the certificate, the scenario, the simulation, the campaign and the ESC bank. Generated from tsftc's types (`tsftc cases --schema`).".into(),
    );
    schema.to_value()
}

/// The schema as the text `tsftc cases --schema` prints and `docs/case.schema.json` holds.
pub fn schema_text() -> String {
    let mut text = serde_json::to_string_pretty(&schema()).unwrap_or_default();
    text.push('\n');
    text
}

/// The case-file reference of the user guide (`docs/guide/cases.md`), generated from the schema
/// so that it lists exactly the keys `tsftc` reads: each section with its keys, types, defaults
/// and meanings, then every type the sections use (`report::schema_reference`).
pub fn reference_markdown() -> String {
    report::schema_reference(
        &schema(),
        "Case files: the reference",
        "<!-- generated from the case types by `pipeline::case::schema::reference_markdown` \
         (the test `schema` checks this file is current); edit the doc comments, not this file -->\n\n\
         A case is one TOML file. Unknown keys are errors (a typo never silently takes a default); \
         values are checked when the file is read, and every error names the file, the section and \
         the key. The JSON Schema of the format is [`docs/case.schema.json`](../case.schema.json) \
         (`tsftc cases --schema`); `tsftc cases --write NAME` writes an embedded case with a \
         `#:schema` line and the schema beside it, so a TOML editor (taplo, Even Better TOML) \
         completes and checks keys.",
    )
}
