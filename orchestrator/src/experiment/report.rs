//! `report.md`: an experiment's numbers as a table beside its figures (relative links, so
//! the folder can be moved or published as it is).

use std::path::{Path, PathBuf};

/// A Markdown table: a header row and rows of already formatted cells.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// A figure written as `<stem>.svg` and `<stem>.png` in the report's folder.
#[derive(Debug, Clone)]
pub struct FigureRef {
    pub caption: String,
    pub stem: String,
}

/// Everything `report.md` shows.
#[derive(Debug, Clone)]
pub struct Report {
    pub title: String,
    /// Paragraphs before the table: what was run, how to read the numbers.
    pub intro: Vec<String>,
    pub table: Table,
    pub figures: Vec<FigureRef>,
}

impl Table {
    /// The table as GitHub-flavoured Markdown ('|' in cells escaped).
    pub fn markdown(&self) -> String {
        let cell = |s: &String| s.replace('|', "\\|");
        let mut out = String::new();
        let row = |cells: &[String]| {
            let v: Vec<String> = cells.iter().map(cell).collect();
            format!("| {} |\n", v.join(" | "))
        };
        out.push_str(&row(&self.header));
        out.push_str(&format!("|{}\n", "---|".repeat(self.header.len())));
        for r in &self.rows {
            out.push_str(&row(r));
        }
        out
    }

    /// The table as aligned plain text for the terminal.
    pub fn plain(&self) -> String {
        let n = self.header.len();
        let mut width = vec![0usize; n];
        for r in std::iter::once(&self.header).chain(&self.rows) {
            for (w, c) in width.iter_mut().zip(r) {
                *w = (*w).max(c.chars().count());
            }
        }
        let mut out = String::new();
        for r in std::iter::once(&self.header).chain(&self.rows) {
            let cells: Vec<String> = r
                .iter()
                .zip(&width)
                .map(|(c, &w)| format!("{c:>w$}"))
                .collect();
            out.push_str(cells.join("  ").trim_end());
            out.push('\n');
        }
        out
    }
}

impl Report {
    /// The whole Markdown text.
    pub fn markdown(&self) -> String {
        let mut out = format!("# {}\n\n", self.title);
        for p in &self.intro {
            out.push_str(p);
            out.push_str("\n\n");
        }
        out.push_str(&self.table.markdown());
        out.push('\n');
        for f in &self.figures {
            out.push_str(&format!(
                "## {}\n\n![{}]({}.png)\n\n[SVG]({}.svg) · [PNG]({}.png)\n\n",
                f.caption, f.caption, f.stem, f.stem, f.stem
            ));
        }
        out
    }

    /// Writes `<dir>/report.md`; returns its path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, String> {
        let path = dir.join("report.md");
        std::fs::write(&path, self.markdown()).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(path)
    }
}

/// A number with `digits` decimals, or "-" when absent or not finite.
pub fn num(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "-".to_owned(),
    }
}
