//! The case format's JSON Schema (generated from the case types, `tsftc cases --schema`)
//! checked by an independent validator (the `jsonschema` crate): it accepts every embedded case
//! as TOML reads it, refuses an unknown key and a wrong type where the reader refuses them, and
//! the copy shipped as docs/case.schema.json is the one the types give.

use pipeline::case::{embedded, schema};

fn validator() -> jsonschema::Validator {
    jsonschema::draft7::new(&schema::schema()).expect("the generated schema is a draft-7 schema")
}

fn toml_value(text: &str) -> serde_json::Value {
    let value: toml::Value = toml::from_str(text).unwrap();
    serde_json::to_value(value).unwrap()
}

#[test]
fn the_schema_accepts_every_embedded_case_and_refuses_what_the_reader_refuses() {
    let v = validator();
    for (name, text) in embedded() {
        let errors: Vec<String> = v
            .iter_errors(&toml_value(text))
            .map(|e| format!("{} at {}", e, e.instance_path()))
            .collect();
        assert!(errors.is_empty(), "{name}: {errors:#?}");
        // and a case written with every section in force
        let written = pipeline::case::written::with_every_section(name, text).unwrap();
        assert!(v.is_valid(&toml_value(&written)), "{name}: written");
    }
    for (text, why) in [
        ("name = \"x\"\n[vehicle]\nmasss = 1.0\n", "a misspelt key"),
        (
            "name = \"x\"\n[tyre]\nmu_peak = \"high\"\n",
            "a string for a number",
        ),
        (
            "name = \"x\"\n[model]\nsensors = \"three-gyros\"\n",
            "an unknown sensor set",
        ),
        ("description = \"no name\"\n", "no name"),
        (
            "name = \"x\"\n[controller]\nrelaxation = \"polya\"\n",
            "a relaxation without its degree",
        ),
        (
            "name = \"x\"\n[campaign]\nmass = 1800.0\n",
            "a number for a distribution",
        ),
    ] {
        assert!(!v.is_valid(&toml_value(text)), "{why}: accepted");
        assert!(
            pipeline::case::Case::parse("x.toml", text).is_err(),
            "{why}: read"
        );
    }
}

/// A generated file of the repository equals what the code gives; with `TSFTC_BLESS=1` it is
/// written anew instead (`TSFTC_BLESS=1 cargo test -p pipeline --test schema`).
fn current(relative: &str, expected: &str) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(relative);
    if std::env::var_os("TSFTC_BLESS").is_some() {
        std::fs::write(&path, expected).unwrap();
    }
    let shipped = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        shipped == expected,
        "{relative} is stale: regenerate it with `TSFTC_BLESS=1 cargo test -p pipeline --test schema`"
    );
}

#[test]
fn the_shipped_schema_and_reference_are_the_ones_the_types_give() {
    current("docs/case.schema.json", &schema::schema_text());
    current("docs/guide/cases.md", &schema::reference_markdown());
}
