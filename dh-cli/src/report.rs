//! The reproduction report: the table of paper vs measured values, as Markdown and as a
//! self-contained HTML page with the figures inline.

use serde::Serialize;

use crate::plot::inline_svg;
use crate::ui::sig;

/// How a measured value compares with the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Agreement {
    /// Within 10 % of the paper's number.
    Agrees,
    /// Within 25 %.
    Close,
    /// Further off.
    Differs,
    /// The paper's qualitative statement holds.
    Holds,
    /// The paper's qualitative statement does not hold.
    DoesNotHold,
    /// Nothing to compare (the paper gives no number).
    NotCompared,
}

impl Agreement {
    /// From a deviation in per cent.
    pub fn of_deviation(d: f64) -> Self {
        if d.abs() <= 10.0 {
            Self::Agrees
        } else if d.abs() <= 25.0 {
            Self::Close
        } else {
            Self::Differs
        }
    }

    /// From whether a qualitative statement holds.
    pub fn of_bool(holds: bool) -> Self {
        if holds {
            Self::Holds
        } else {
            Self::DoesNotHold
        }
    }

    /// What the words of [`Agreement::text`] mean.
    pub const LEGEND: &'static str = "agrees: within 10 % of the paper; close: within 25 %; \
        differs: further off; holds / does not hold: the paper's statement.";

    /// Short text for the tables.
    pub fn text(self) -> &'static str {
        match self {
            Self::Agrees => "agrees",
            Self::Close => "close",
            Self::Differs => "differs",
            Self::Holds => "holds",
            Self::DoesNotHold => "does not hold",
            Self::NotCompared => "-",
        }
    }
}

/// One row of the comparison table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The experiment (and the paper's figure).
    pub experiment: String,
    /// What is compared.
    pub quantity: String,
    /// The unit of `paper` and `measured` (empty: dimensionless).
    pub unit: String,
    /// The paper's number, if it gives one.
    pub paper: Option<f64>,
    /// The paper's statement as text.
    pub paper_text: String,
    /// The measured number.
    pub measured: Option<f64>,
    /// The measured value as text.
    pub measured_text: String,
    /// (measured - paper) / paper x 100, when both are numbers.
    pub deviation_percent: Option<f64>,
    /// How they compare.
    pub agreement: Agreement,
}

impl Row {
    /// A row comparing two numbers, shown with `digits` significant digits.
    pub fn number(
        experiment: &str,
        quantity: &str,
        unit: &str,
        paper: f64,
        measured: Option<f64>,
        digits: usize,
    ) -> Self {
        let deviation = measured.map(|m| (m - paper) / paper * 100.0);
        Self {
            experiment: experiment.to_owned(),
            quantity: quantity.to_owned(),
            unit: unit.to_owned(),
            paper: Some(paper),
            paper_text: with_unit(&sig(paper, digits), unit),
            measured,
            measured_text: measured.map_or("not measured".to_owned(), |m| {
                with_unit(&sig(m, digits.max(3)), unit)
            }),
            deviation_percent: deviation,
            agreement: deviation.map_or(Agreement::Differs, Agreement::of_deviation),
        }
    }

    /// A row comparing a qualitative statement with a measured number in `unit` (empty:
    /// dimensionless), shown with `digits` significant digits.
    pub fn statement(
        experiment: &str,
        quantity: &str,
        unit: &str,
        paper_text: &str,
        measured: f64,
        digits: usize,
        agreement: Agreement,
    ) -> Self {
        Self {
            experiment: experiment.to_owned(),
            quantity: quantity.to_owned(),
            unit: unit.to_owned(),
            paper: None,
            paper_text: paper_text.to_owned(),
            measured: Some(measured),
            measured_text: with_unit(&sig(measured, digits), unit),
            deviation_percent: None,
            agreement,
        }
    }

    fn deviation_text(&self) -> String {
        self.deviation_percent
            .map_or("-".to_owned(), |d| format!("{d:+.1} %"))
    }

    /// The row's cells as text, in the order of [`COMPARISON_HEAD`].
    fn cells(&self) -> [String; 6] {
        [
            self.experiment.clone(),
            self.quantity.clone(),
            self.paper_text.clone(),
            self.measured_text.clone(),
            self.deviation_text(),
            self.agreement.text().to_owned(),
        ]
    }
}

/// The columns of the comparison table.
const COMPARISON_HEAD: [&str; 6] = [
    "experiment",
    "quantity",
    "paper",
    "measured",
    "deviation",
    "agreement",
];

fn with_unit(v: &str, unit: &str) -> String {
    if unit.is_empty() {
        v.to_owned()
    } else {
        format!("{v} {unit}")
    }
}

/// A figure of the report: its caption, the SVG text and the file it is saved as.
#[derive(Debug, Clone)]
pub struct ReportFigure {
    /// Caption.
    pub caption: String,
    /// Path relative to the report.
    pub path: String,
    /// The SVG document.
    pub svg: String,
}

/// A table of the report below the notes (e.g. switching and energy), with a line of text
/// above it.
#[derive(Debug, Clone)]
pub struct Section {
    /// Heading.
    pub title: String,
    /// The text above the table.
    pub text: String,
    /// Column heads.
    pub head: Vec<String>,
    /// The rows, as many cells as heads.
    pub rows: Vec<Vec<String>>,
}

/// Everything the report shows.
#[derive(Debug, Clone)]
pub struct Report {
    /// Title.
    pub title: String,
    /// Lines under the title (mode, timing, versions).
    pub header: Vec<String>,
    /// A warning shown prominently (quick mode).
    pub warning: Option<String>,
    /// The comparison table.
    pub rows: Vec<Row>,
    /// Notes on the choices behind the numbers.
    pub notes: Vec<String>,
    /// Further tables, after the notes.
    pub sections: Vec<Section>,
    /// The figures.
    pub figures: Vec<ReportFigure>,
    /// The files written beside the report (path, what it holds).
    pub files: Vec<(String, String)>,
}

fn md_escape(s: &str) -> String {
    s.replace('|', "\\|")
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A Markdown table: the head, the rule and the rows, every cell escaped.
fn md_table(head: &[String], rows: impl IntoIterator<Item = impl AsRef<[String]>>) -> String {
    let row = |cells: &[String]| {
        let cells: Vec<String> = cells.iter().map(|c| md_escape(c)).collect();
        format!("| {} |\n", cells.join(" | "))
    };
    let mut s = row(head);
    s.push_str(&format!("|{}\n", "---|".repeat(head.len())));
    for r in rows {
        s.push_str(&row(r.as_ref()));
    }
    s
}

/// An HTML table row `<tr{attrs}>`: each cell `(tag, text)` as `<tag>text</tag>`, the text
/// escaped (a tag may carry attributes: `td class="num"`).
fn html_row<'a>(attrs: &str, cells: impl IntoIterator<Item = (&'a str, &'a str)>) -> String {
    let mut s = format!("<tr{attrs}>");
    for (tag, text) in cells {
        let name = tag.split(' ').next().unwrap_or(tag);
        s.push_str(&format!("<{tag}>{}</{name}>", html_escape(text)));
    }
    s.push_str("</tr>\n");
    s
}

impl Report {
    /// The report as Markdown; figures are linked as files beside it.
    pub fn markdown(&self) -> String {
        let mut s = format!("# {}\n\n", self.title);
        for h in &self.header {
            s.push_str(&format!("{h}  \n"));
        }
        if let Some(w) = &self.warning {
            s.push_str(&format!("\n> **{w}**\n"));
        }
        s.push_str("\n## Paper vs measured\n\n");
        let head = COMPARISON_HEAD.map(str::to_owned);
        s.push_str(&md_table(&head, self.rows.iter().map(Row::cells)));
        s.push_str(&format!("\n{}\n", Agreement::LEGEND));
        s.push_str("\n## Notes\n\n");
        for n in &self.notes {
            s.push_str(&format!("- {n}\n"));
        }
        for sec in &self.sections {
            s.push_str(&format!("\n## {}\n\n{}\n\n", sec.title, sec.text));
            s.push_str(&md_table(&sec.head, &sec.rows));
        }
        s.push_str("\n## Figures\n\n");
        for f in &self.figures {
            s.push_str(&format!(
                "### {}\n\n![{}]({})\n\n",
                f.caption, f.caption, f.path
            ));
        }
        s.push_str("## Files\n\n");
        for (p, what) in &self.files {
            s.push_str(&format!("- `{p}`: {what}\n"));
        }
        s
    }

    /// The report as one self-contained HTML page: styles and figures inline.
    pub fn html(&self) -> String {
        let mut s = String::from(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n",
        );
        s.push_str(&format!("<title>{}</title>\n", html_escape(&self.title)));
        s.push_str(
            "<style>\n\
             body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 2em auto; \
             max-width: 1000px; padding: 0 1em; color: #222; line-height: 1.45; }\n\
             h1 { font-size: 1.6em; } h2 { margin-top: 1.8em; border-bottom: 1px solid #ddd; }\n\
             table { border-collapse: collapse; width: 100%; font-size: 0.92em; }\n\
             th, td { border: 1px solid #ccc; padding: 0.35em 0.55em; text-align: left; \
             vertical-align: top; }\n\
             th { background: #f3f3f3; } td.num { text-align: right; white-space: nowrap; }\n\
             tr.agrees td.agreement { background: #e3f4e1; } tr.close td.agreement { \
             background: #fbf3d5; }\n\
             tr.differs td.agreement { background: #f9dede; }\n\
             .warning { background: #fff4ce; border: 1px solid #e0c060; padding: 0.7em 1em; \
             font-weight: bold; }\n\
             figure { margin: 1.5em 0; } figcaption { font-weight: 600; margin-bottom: 0.3em; }\n\
             figure svg { max-width: 100%; height: auto; border: 1px solid #eee; }\n\
             code { background: #f5f5f5; padding: 0 0.2em; }\n\
             </style>\n</head>\n<body>\n",
        );
        s.push_str(&format!("<h1>{}</h1>\n<p>", html_escape(&self.title)));
        s.push_str(
            &self
                .header
                .iter()
                .map(|h| html_escape(h))
                .collect::<Vec<_>>()
                .join("<br>\n"),
        );
        s.push_str("</p>\n");
        if let Some(w) = &self.warning {
            s.push_str(&format!("<p class=\"warning\">{}</p>\n", html_escape(w)));
        }
        s.push_str("<h2>Paper vs measured</h2>\n<table>\n");
        s.push_str(&html_row("", COMPARISON_HEAD.iter().map(|h| ("th", *h))));
        let tags = [
            "td",
            "td",
            "td class=\"num\"",
            "td class=\"num\"",
            "td class=\"num\"",
            "td class=\"agreement\"",
        ];
        for r in &self.rows {
            let class = match r.agreement {
                Agreement::Agrees | Agreement::Holds => "agrees",
                Agreement::Close => "close",
                Agreement::Differs | Agreement::DoesNotHold => "differs",
                Agreement::NotCompared => "none",
            };
            let cells = r.cells();
            let cells = tags.iter().zip(&cells).map(|(t, c)| (*t, c.as_str()));
            s.push_str(&html_row(&format!(" class=\"{class}\""), cells));
        }
        s.push_str(&format!(
            "</table>\n<p><small>{}</small></p>\n<h2>Notes</h2>\n<ul>\n",
            html_escape(Agreement::LEGEND)
        ));
        for n in &self.notes {
            s.push_str(&format!("<li>{}</li>\n", html_escape(n)));
        }
        s.push_str("</ul>\n");
        for sec in &self.sections {
            s.push_str(&format!(
                "<h2>{}</h2>\n<p>{}</p>\n<table>\n",
                html_escape(&sec.title),
                html_escape(&sec.text)
            ));
            s.push_str(&html_row("", sec.head.iter().map(|h| ("th", h.as_str()))));
            for r in &sec.rows {
                s.push_str(&html_row("", r.iter().map(|c| ("td", c.as_str()))));
            }
            s.push_str("</table>\n");
        }
        s.push_str("<h2>Figures</h2>\n");
        for f in &self.figures {
            s.push_str(&format!(
                "<figure>\n<figcaption>{}</figcaption>\n{}\n</figure>\n",
                html_escape(&f.caption),
                inline_svg(&f.svg)
            ));
        }
        s.push_str("<h2>Files</h2>\n<ul>\n");
        for (p, what) in &self.files {
            s.push_str(&format!(
                "<li><code>{}</code>: {}</li>\n",
                html_escape(p),
                html_escape(what)
            ));
        }
        s.push_str("</ul>\n</body>\n</html>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_and_pages() {
        let r = Row::number(
            "Force bandwidth",
            "-90 deg bandwidth",
            "rad/s",
            228.0,
            Some(240.0),
            3,
        );
        assert!((r.deviation_percent.unwrap() - 5.263).abs() < 1e-3);
        assert_eq!(r.agreement, Agreement::Agrees);
        assert_eq!(Agreement::of_deviation(-20.0), Agreement::Close);
        assert_eq!(Agreement::of_deviation(30.0), Agreement::Differs);
        let missing = Row::number("x", "y", "", 1.0, None, 3);
        assert_eq!(missing.agreement, Agreement::Differs);
        let report = Report {
            title: "T <&>".into(),
            header: vec!["h".into()],
            warning: Some("quick".into()),
            rows: vec![r],
            notes: vec!["n | m".into()],
            sections: vec![Section {
                title: "S".into(),
                text: "t".into(),
                head: vec!["a".into(), "b".into()],
                rows: vec![vec!["1".into(), "2 & 3".into()]],
            }],
            figures: vec![ReportFigure {
                caption: "c".into(),
                path: "a.svg".into(),
                svg: "<?xml version=\"1.0\"?>\n<svg></svg>".into(),
            }],
            files: vec![("a.svg".into(), "a figure".into())],
        };
        let md = report.markdown();
        assert!(
            md.contains("| Force bandwidth | -90 deg bandwidth | 228 rad/s | 240 rad/s | +5.3 % |")
        );
        assert!(md.contains("n \\| m") || md.contains("n | m"));
        assert!(md.contains("## S\n\nt\n\n| a | b |\n|---|---|\n| 1 | 2 & 3 |\n"));
        let html = report.html();
        assert!(html.contains("<tr><td>1</td><td>2 &amp; 3</td></tr>"));
        assert!(html.contains("T &lt;&amp;&gt;"));
        assert!(html.contains("<svg></svg>") && !html.contains("<?xml"));
    }
}
