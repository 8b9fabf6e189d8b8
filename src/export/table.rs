//! Tables for papers: Markdown, CSV and LaTeX from the same rows.

/// A metric for a table cell: `digits` decimals, "–" where it could not be computed.
pub fn cell(v: Option<f64>, digits: usize) -> String {
    v.map(|v| format!("{v:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

/// A table of strings; the first row is the header.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn markdown(&self) -> String {
        let mut s = format!("| {} |\n", self.header.join(" | "));
        s += &format!(
            "|{}\n",
            self.header.iter().map(|_| "---|").collect::<String>()
        );
        for r in &self.rows {
            s += &format!("| {} |\n", r.join(" | "));
        }
        s
    }

    pub fn csv(&self) -> String {
        let cell = |c: &String| {
            if c.contains([',', '"', '\n']) {
                format!("\"{}\"", c.replace('"', "\"\""))
            } else {
                c.clone()
            }
        };
        let line = |r: &Vec<String>| r.iter().map(cell).collect::<Vec<_>>().join(",");
        let mut s = line(&self.header) + "\n";
        for r in &self.rows {
            s += &(line(r) + "\n");
        }
        s
    }

    pub fn latex(&self) -> String {
        let esc = |c: &String| {
            c.replace('\\', "\\textbackslash{}")
                .replace('%', "\\%")
                .replace('_', "\\_")
                .replace('&', "\\&")
                .replace('#', "\\#")
                .replace('>', "$>$")
                .replace('δ', "$\\delta$")
                .replace('–', "--")
        };
        let cols = format!("l{}", "c".repeat(self.header.len().saturating_sub(1)));
        let mut s = format!("\\begin{{tabular}}{{{cols}}}\n");
        s += &format!(
            "{} \\\\ \\hline\\hline\n",
            self.header.iter().map(esc).collect::<Vec<_>>().join(" & ")
        );
        for r in &self.rows {
            s += &format!(
                "{} \\\\\n",
                r.iter().map(esc).collect::<Vec<_>>().join(" & ")
            );
        }
        s += "\\end{tabular}\n";
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_formats() {
        let t = Table {
            header: vec!["Method".into(), ">3 (%)".into()],
            rows: vec![vec!["a_b, c".into(), "1.5".into()]],
        };
        assert_eq!(
            t.markdown(),
            "| Method | >3 (%) |\n|---|---|\n| a_b, c | 1.5 |\n"
        );
        assert_eq!(t.csv(), "Method,>3 (%)\n\"a_b, c\",1.5\n");
        assert!(t.latex().contains("a\\_b, c & 1.5 \\\\"));
        assert!(t.latex().contains("$>$3 (\\%)"));
    }
}
