//! The pipeline's modules import each other in data-flow order only: each module may use the
//! modules before it in [`ORDER`], never one after it, so there are no circular imports. The
//! check reads the sources (`use crate::…` and `crate::…::` paths), so a new cycle fails here.

use std::path::Path;

/// Data-flow order; `error`, `json_float` (result files' numbers) and the crate root (`Error`,
/// `Progress`, `Silent`) come first. The two seams sit in the flow: `plant` after the shared
/// design stages its front ends call, `law` after the plant it runs on.
const ORDER: [&str; 14] = [
    "error",
    "json_float",
    "case",
    "label",
    "matrices",
    "design",
    "plant",
    "law",
    "simulate",
    "campaign",
    "report",
    "run",
    "output",
    "bench",
];

/// Crate-root items every module may use.
const ROOT_ITEMS: [&str; 3] = ["Error", "Progress", "Silent"];

fn sources(dir: &Path, out: &mut Vec<(String, String)>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push((
                path.display().to_string(),
                std::fs::read_to_string(&path).unwrap(),
            ));
        }
    }
}

/// The top-level module a source file belongs to (`src/case/campaign.rs` → `case`).
fn module_of(path: &str, src: &Path) -> Option<String> {
    let rel = Path::new(path).strip_prefix(src).ok()?;
    let first = rel
        .components()
        .next()?
        .as_os_str()
        .to_string_lossy()
        .into_owned();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib").then_some(name)
}

/// Every top-level module named after `crate::` in the code of `text` (comments and doc links
/// are not imports), with braces expanded one level.
fn crate_references(text: &str) -> Vec<String> {
    let code: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    let text = code.as_str();
    let mut found = Vec::new();
    for (i, _) in text.match_indices("crate::") {
        let rest = &text[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            for item in inner.split(',') {
                let head = item.trim().split("::").next().unwrap_or("").to_string();
                found.push(head);
            }
        } else {
            let head: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            found.push(head);
        }
    }
    found
}

#[test]
fn modules_import_only_earlier_modules() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut checked = 0;
    for (path, text) in &files {
        let Some(module) = module_of(path, &src) else {
            continue;
        };
        let rank = ORDER
            .iter()
            .position(|m| *m == module)
            .unwrap_or_else(|| panic!("{path}: module '{module}' is missing from ORDER"));
        for used in crate_references(text) {
            if used.is_empty() || ROOT_ITEMS.contains(&used.as_str()) {
                continue;
            }
            let used_rank = ORDER
                .iter()
                .position(|m| *m == used)
                .unwrap_or_else(|| panic!("{path}: uses unknown module crate::{used}"));
            assert!(
                used_rank <= rank,
                "{path}: module '{module}' uses crate::{used}, which comes after it in the data flow"
            );
            checked += 1;
        }
    }
    assert!(checked > 20, "only {checked} crate references found");
}

#[test]
fn the_reference_scanner_sees_braced_and_plain_paths() {
    let refs = crate_references("use crate::{case::Case, Error};\nlet x = crate::fit::run_fit(c);");
    assert_eq!(refs, vec!["case", "Error", "fit"]);
}
