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

/// One line of Markdown from a (possibly multi-line) doc comment.
fn one_line(text: &str) -> String {
    text.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace('|', "\\|")
}

/// A schema's type in words: `number`, `string`, a referenced definition (linked), a list of
/// them, one of several, or `any`.
fn type_words(s: &serde_json::Value) -> String {
    let reference = |r: &str| {
        let name = r.trim_start_matches("#/definitions/");
        format!("[{name}](#{})", name.to_lowercase())
    };
    if let Some(r) = s.get("$ref").and_then(|r| r.as_str()) {
        return reference(r);
    }
    for key in ["allOf", "anyOf", "oneOf"] {
        if let Some(list) = s.get(key).and_then(|v| v.as_array()) {
            let words: Vec<String> = list
                .iter()
                .filter(|v| v.get("type").and_then(|t| t.as_str()) != Some("null"))
                .map(type_words)
                .collect();
            if !words.is_empty() && key == "allOf" || words.len() == 1 {
                return words.join(", ");
            }
            if !words.is_empty() {
                return words.join(" or ");
            }
        }
    }
    if let Some(c) = s.get("const") {
        return format!("`{c}`");
    }
    if let Some(values) = s.get("enum").and_then(|v| v.as_array()) {
        return values
            .iter()
            .map(|v| format!("`{v}`"))
            .collect::<Vec<_>>()
            .join(", ");
    }
    match s.get("type") {
        Some(serde_json::Value::String(t)) if t == "array" => {
            format!(
                "list of {}",
                s.get("items").map_or("any".into(), type_words)
            )
        }
        Some(serde_json::Value::String(t)) => t.clone(),
        Some(serde_json::Value::Array(ts)) => ts
            .iter()
            .filter_map(|t| t.as_str())
            .filter(|t| *t != "null")
            .collect::<Vec<_>>()
            .join(" or "),
        _ => "any".into(),
    }
}

/// The key table of an object schema.
fn key_table(object: &serde_json::Value, out: &mut String) {
    let Some(props) = object.get("properties").and_then(|p| p.as_object()) else {
        return;
    };
    let required: Vec<&str> = (object.get("required").and_then(|r| r.as_array()))
        .map(|r| r.iter().filter_map(|v| v.as_str()).collect())
        .unwrap_or_default();
    *out += "| key | type | default | meaning |\n|---|---|---|---|\n";
    for (key, p) in props {
        let default = match p.get("default") {
            _ if required.contains(&key.as_str()) => "required".to_string(),
            None | Some(serde_json::Value::Null) => "—".to_string(),
            Some(d) => format!("`{}`", d.to_string().replace('|', "\\|")),
        };
        *out += &format!(
            "| `{key}` | {} | {default} | {} |\n",
            type_words(p),
            one_line(p.get("description").and_then(|d| d.as_str()).unwrap_or(""))
        );
    }
}

/// The case-file reference of the user guide (`docs/guide/cases.md`), generated from the schema
/// so that it lists exactly the keys `tsftc` reads: each section with its keys, types, defaults
/// and meanings, then every type the sections use.
pub fn reference_markdown() -> String {
    let s = schema();
    let mut out = String::from(
        "# Case files: the reference\n\n\
         <!-- generated from the case types by `pipeline::case::schema::reference_markdown` \
         (the test `schema` checks this file is current); edit the doc comments, not this file -->\n\n\
         A case is one TOML file. Unknown keys are errors (a typo never silently takes a default); \
         values are checked when the file is read, and every error names the file, the section and \
         the key. The JSON Schema of the format is [`docs/case.schema.json`](../case.schema.json) \
         (`tsftc cases --schema`); `tsftc cases --write NAME` writes an embedded case with a \
         `#:schema` line and the schema beside it, so a TOML editor (taplo, Even Better TOML) \
         completes and checks keys.\n\n## Top level\n\n",
    );
    key_table(&s, &mut out);
    let definitions = s
        .get("definitions")
        .and_then(|d| d.as_object())
        .cloned()
        .unwrap_or_default();
    out += "\n## Sections and types\n";
    for (name, d) in &definitions {
        out += &format!("\n### {name}\n\n");
        if let Some(text) = d.get("description").and_then(|t| t.as_str()) {
            out += &format!("{}\n\n", one_line(text));
        }
        if d.get("properties").is_some() {
            key_table(d, &mut out);
        } else if let Some(cases) = d
            .get("oneOf")
            .or_else(|| d.get("anyOf"))
            .and_then(|v| v.as_array())
        {
            out += "One of:\n\n";
            for c in cases {
                let kind = (c.get("properties").and_then(|p| p.as_object()))
                    .and_then(|p| p.values().find_map(|v| v.get("const")))
                    .map(|k| format!("`{k}`"))
                    .unwrap_or_else(|| type_words(c));
                let text = one_line(c.get("description").and_then(|t| t.as_str()).unwrap_or(""));
                out += &format!("- {kind}: {text}\n");
                if c.get("properties").is_some() {
                    let mut table = String::new();
                    key_table(c, &mut table);
                    for line in table.lines() {
                        out += &format!("  {line}\n");
                    }
                }
            }
        } else {
            out += &format!("Type: {}.\n", type_words(d));
        }
    }
    out
}
