//! The report as data, and its one rendering: a [`Document`] is a headline and sections of
//! paragraphs, warnings, lists, tables, preformatted text and figures; the pipeline fills it
//! (every plant and law contributes sections), and [`Document::render`] turns it into one
//! self-contained HTML page through the template `templates/report.html` (minijinja, with HTML
//! auto-escaping: text is never markup; only the SVG figures this crate rendered are inserted
//! as they are). Every case's page has the same structure.

use crate::ReportError;
use serde::Serialize;
use std::collections::BTreeMap;

/// The report.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Document {
    /// Page title.
    pub title: String,
    /// One line under the title (the case's description).
    pub description: String,
    /// The headline.
    pub verdict: Verdict,
    /// The sections, in order.
    pub sections: Vec<Section>,
}

/// The headline: its colour, its text, and notes below it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Verdict {
    /// Green (true) or red.
    pub ok: bool,
    /// The headline's text.
    pub text: String,
    /// Notes shown as warnings under it.
    pub notes: Vec<String>,
}

/// A section with an id (the page's anchors and tests find it by the id).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Section {
    /// Anchor id.
    pub id: String,
    /// Heading.
    pub heading: String,
    /// Content, in order.
    pub blocks: Vec<Block>,
}

/// A piece of a section.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Block {
    /// A paragraph of plain text.
    Paragraph {
        /// The text.
        text: String,
    },
    /// A highlighted warning.
    Warning {
        /// The text.
        text: String,
    },
    /// A bulleted list.
    List {
        /// The items.
        items: Vec<String>,
    },
    /// A table with a header row.
    Table {
        /// Column headings.
        header: Vec<String>,
        /// Rows of cells.
        rows: Vec<Vec<String>>,
    },
    /// Preformatted text (matrices).
    Pre {
        /// The text.
        text: String,
    },
    /// A figure by name (its SVG is given to [`Document::render`]) with a caption.
    Figure {
        /// The figure's name.
        name: String,
        /// Its caption.
        caption: String,
    },
}

impl Section {
    /// An empty section.
    pub fn new(id: &str, heading: &str) -> Self {
        Self {
            id: id.into(),
            heading: heading.into(),
            blocks: Vec::new(),
        }
    }

    /// Appends a paragraph.
    pub fn p(&mut self, text: impl Into<String>) -> &mut Self {
        self.blocks.push(Block::Paragraph { text: text.into() });
        self
    }

    /// Appends a warning.
    pub fn warn(&mut self, text: impl Into<String>) -> &mut Self {
        self.blocks.push(Block::Warning { text: text.into() });
        self
    }

    /// Appends a list.
    pub fn list(&mut self, items: Vec<String>) -> &mut Self {
        self.blocks.push(Block::List { items });
        self
    }

    /// Appends a table.
    pub fn table(&mut self, header: &[&str], rows: Vec<Vec<String>>) -> &mut Self {
        self.blocks.push(Block::Table {
            header: header.iter().map(|h| h.to_string()).collect(),
            rows,
        });
        self
    }

    /// Appends preformatted text.
    pub fn pre(&mut self, text: impl Into<String>) -> &mut Self {
        self.blocks.push(Block::Pre { text: text.into() });
        self
    }

    /// Appends a figure.
    pub fn figure(&mut self, name: &str, caption: impl Into<String>) -> &mut Self {
        self.blocks.push(Block::Figure {
            name: name.into(),
            caption: caption.into(),
        });
        self
    }
}

const TEMPLATE: &str = include_str!("../templates/report.html");

/// An SVG document as an inline element: without its XML prolog.
fn inline_svg(svg: &str) -> String {
    let svg = svg.trim_start_matches(|c| c != '<');
    let svg = svg
        .strip_prefix("<?xml")
        .map_or(svg, |rest| rest.split_once("?>").map_or(rest, |(_, r)| r));
    svg.trim().to_string()
}

impl Document {
    /// The sections' figures by name, each once, in order.
    pub fn figure_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for s in &self.sections {
            for b in &s.blocks {
                if let Block::Figure { name, .. } = b {
                    if !names.contains(name) {
                        names.push(name.clone());
                    }
                }
            }
        }
        names
    }

    /// The self-contained HTML page; `svgs` maps a figure's name to its SVG (from
    /// [`crate::render_svg`]).
    ///
    /// # Errors
    /// [`ReportError::Page`] when a figure the document shows has no SVG, or the template
    /// fails.
    pub fn render(&self, svgs: &BTreeMap<String, String>) -> Result<String, ReportError> {
        let mut figures = BTreeMap::new();
        for name in self.figure_names() {
            let svg = svgs.get(&name).ok_or_else(|| {
                ReportError::Page(format!(
                    "the report shows figure '{name}', which was not rendered"
                ))
            })?;
            figures.insert(name, inline_svg(svg));
        }
        let mut env = minijinja::Environment::new();
        env.add_template("report.html", TEMPLATE)
            .map_err(|e| ReportError::Page(format!("report template: {e}")))?;
        let tmpl = env
            .get_template("report.html")
            .map_err(|e| ReportError::Page(format!("report template: {e}")))?;
        tmpl.render(minijinja::context! {
            doc => minijinja::Value::from(minijinja::value::Serde(self)),
            figures => minijinja::Value::from(minijinja::value::Serde(&figures)),
        })
        .map_err(|e| ReportError::Page(format!("report template: {e}")))
    }
}

/// Formats a matrix as rows of numbers for a preformatted block.
pub fn matrix_text(rows: &[Vec<f64>]) -> String {
    rows.iter()
        .map(|r| {
            r.iter()
                .map(|v| format!("{v:>11.4}"))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_figures_are_inline_and_the_page_is_complete() {
        let mut s = Section::new("s1", "x > y");
        s.p("1 < 2 & <script>")
            .table(&["k", "v"], vec![vec!["<".into(), "&".into()]])
            .figure("fig", "a caption");
        let doc = Document {
            title: "a <b> & c".into(),
            description: String::new(),
            verdict: Verdict {
                ok: true,
                text: "verified \"here\"".into(),
                notes: vec!["note".into()],
            },
            sections: vec![s],
        };
        let svgs = BTreeMap::from([(
            "fig".to_string(),
            "<?xml version=\"1.0\"?>\n<svg width=\"1\"><circle/></svg>".to_string(),
        )]);
        let page = doc.render(&svgs).unwrap();
        assert!(page.starts_with("<!DOCTYPE html>") && page.trim_end().ends_with("</html>"));
        assert!(page.contains("a &lt;b&gt; &amp; c"), "{page}");
        assert!(page.contains("1 &lt; 2 &amp; &lt;script&gt;"), "{page}");
        assert!(!page.contains("<script>"));
        assert!(page.contains("<svg width=\"1\"><circle/></svg>") && !page.contains("<?xml"));
        assert!(page.contains("<h2 id=\"s1\">x &gt; y</h2>"), "{page}");
        assert!(page.contains("class=\"ok\""));
        // a figure the page shows must have been rendered
        let missing = doc.render(&BTreeMap::new()).unwrap_err().to_string();
        assert!(missing.contains("'fig'"), "{missing}");
    }
}
