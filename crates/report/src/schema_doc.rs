//! A JSON Schema (draft 7, as `schemars` writes it) as a Markdown reference page: the root
//! object's keys, then every definition — its keys with their types, defaults and meanings, or
//! the cases of a tagged union. The pipeline renders the case format's reference with it.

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

/// The reference page of `schema`: a `# title`, the `intro` paragraph, the root's keys, then
/// every definition.
pub fn schema_reference(schema: &serde_json::Value, title: &str, intro: &str) -> String {
    let s = schema;
    let mut out = format!("# {title}\n\n{intro}\n\n## Top level\n\n");
    key_table(s, &mut out);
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
