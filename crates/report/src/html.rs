//! A small builder for the self-contained HTML report: escaped text, tables, inline SVG; no
//! scripts, no network.

/// Escapes text for HTML content and attributes.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// The report under construction.
pub struct Html {
    body: String,
    title: String,
}

const STYLE: &str = "body{font-family:DejaVu Sans,Helvetica,Arial,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
h1{border-bottom:2px solid #1f77b4}h2{margin-top:2em;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;margin:0.8em 0;font-size:0.92em}td,th{border:1px solid #bbb;padding:0.25em 0.6em;text-align:right}\
th{background:#eef3f8}td:first-child,th:first-child{text-align:left}.ok{color:#1a7f1a;font-weight:bold}.bad{color:#b00;font-weight:bold}\
.warn{background:#fff4e0;border-left:4px solid #e69500;padding:0.6em 1em}pre{background:#f6f6f6;padding:0.6em;overflow-x:auto}\
figure{margin:1em 0}figure svg{max-width:100%;height:auto}";

impl Html {
    /// A new document.
    pub fn new(title: &str) -> Self {
        Self {
            body: format!("<h1>{}</h1>\n", escape(title)),
            title: title.to_string(),
        }
    }

    /// A section heading with an id (for links and tests).
    pub fn section(&mut self, id: &str, heading: &str) -> &mut Self {
        self.body += &format!("<h2 id=\"{}\">{}</h2>\n", escape(id), escape(heading));
        self
    }

    /// A paragraph of plain text.
    pub fn p(&mut self, text: &str) -> &mut Self {
        self.body += &format!("<p>{}</p>\n", escape(text));
        self
    }

    /// A highlighted warning paragraph.
    pub fn warn(&mut self, text: &str) -> &mut Self {
        self.body += &format!("<p class=\"warn\">{}</p>\n", escape(text));
        self
    }

    /// A verdict: green "ok" text or red "bad" text.
    pub fn verdict(&mut self, ok: bool, text: &str) -> &mut Self {
        let class = if ok { "ok" } else { "bad" };
        self.body += &format!("<p class=\"{class}\">{}</p>\n", escape(text));
        self
    }

    /// A bulleted list.
    pub fn list(&mut self, items: &[String]) -> &mut Self {
        self.body += "<ul>\n";
        for i in items {
            self.body += &format!("<li>{}</li>\n", escape(i));
        }
        self.body += "</ul>\n";
        self
    }

    /// A table with a header row.
    pub fn table(&mut self, header: &[&str], rows: &[Vec<String>]) -> &mut Self {
        self.body += "<table>\n<tr>";
        for h in header {
            self.body += &format!("<th>{}</th>", escape(h));
        }
        self.body += "</tr>\n";
        for r in rows {
            self.body += "<tr>";
            for c in r {
                self.body += &format!("<td>{}</td>", escape(c));
            }
            self.body += "</tr>\n";
        }
        self.body += "</table>\n";
        self
    }

    /// Preformatted text.
    pub fn pre(&mut self, text: &str) -> &mut Self {
        self.body += &format!("<pre>{}</pre>\n", escape(text));
        self
    }

    /// An inline SVG figure with a caption (the SVG comes from [`crate::render_svg`]).
    pub fn figure(&mut self, svg: &str, caption: &str) -> &mut Self {
        let svg = svg.trim_start_matches(|c| c != '<');
        let svg = svg
            .strip_prefix("<?xml")
            .map_or(svg, |rest| rest.split_once("?>").map_or(rest, |(_, r)| r));
        self.body += &format!(
            "<figure>{}<figcaption>{}</figcaption></figure>\n",
            svg.trim(),
            escape(caption)
        );
        self
    }

    /// The whole document.
    pub fn finish(&self) -> String {
        format!(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{}</body>\n</html>\n",
            escape(&self.title),
            self.body
        )
    }
}

/// Formats a matrix as rows of numbers for a `<pre>` block.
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
    fn text_is_escaped_and_the_document_is_complete() {
        let mut h = Html::new("a <b> & c");
        h.section("s1", "x > y")
            .p("1 < 2")
            .table(&["k", "v"], &[vec!["<".into(), "&".into()]]);
        let doc = h.finish();
        assert!(doc.starts_with("<!DOCTYPE html>") && doc.trim_end().ends_with("</html>"));
        assert!(
            doc.contains("a &lt;b&gt; &amp; c")
                && doc.contains("1 &lt; 2")
                && !doc.contains("<script")
        );
    }
}
