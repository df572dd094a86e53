//! A command's report on standard output, and the pieces its Markdown is made of: tables,
//! numbers with their intervals, the date and the command line of a result.
//!
//! A reader that has gone (`| head -1`) is no error: the report is dropped and the run and its
//! files go on (`println!` panicked); any other failure to write (a full disk) is an error of
//! the environment, exit 74.

use radar_ism::{Error, Result};
use std::fmt::{self, Display};
use std::io::Write as _;

/// Writes a line of a command's report on standard output ([`line()`]); `return`s the error from
/// the calling function if standard output fails for another reason than a reader gone.
#[macro_export]
macro_rules! report {
    ($($arg:tt)*) => {
        $crate::report::line(format_args!($($arg)*))?
    };
}

/// Writes `args` and a newline on standard output ([`report!`] says it shorter).
pub fn line(args: fmt::Arguments<'_>) -> Result<()> {
    checked(writeln!(std::io::stdout().lock(), "{args}"))
}

/// Writes `text` as it is (a whole Markdown report) on standard output.
pub fn text(text: &str) -> Result<()> {
    checked(std::io::stdout().lock().write_all(text.as_bytes()))
}

fn checked(written: std::io::Result<()>) -> Result<()> {
    match written {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::io("standard output", e))
        }
        _ => Ok(()),
    }
}

/// A Markdown table: `| a | b |`, `|---|---|`, then a line a row.
#[derive(Debug, Clone)]
pub struct Table {
    text: String,
}

impl Table {
    /// A table with these column headers.
    pub fn new<S: AsRef<str>>(header: &[S]) -> Self {
        let mut t = Self { text: String::new() };
        t.push(header.iter().map(AsRef::as_ref));
        t.text.push('|');
        t.text.push_str(&"---|".repeat(header.len()));
        t.text.push('\n');
        t
    }

    /// A row of cells.
    pub fn row<I: IntoIterator<Item = D>, D: Display>(mut self, cells: I) -> Self {
        self.push(cells);
        self
    }

    /// Appends a row of cells.
    pub fn push<I: IntoIterator<Item = D>, D: Display>(&mut self, cells: I) {
        self.text.push('|');
        for c in cells {
            // An empty cell is `| |`, as a hand-written table has it.
            match c.to_string() {
                c if c.is_empty() => self.text.push_str(" |"),
                c => self.text.push_str(&format!(" {c} |")),
            }
        }
        self.text.push('\n');
    }
}

impl Display for Table {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

/// `v [lo, hi]` to three decimals.
pub fn with_interval(v: f64, [lo, hi]: [f64; 2]) -> String {
    format!("{v:.3} [{lo:.3}, {hi:.3}]")
}

/// `+v [+lo, +hi]` to three decimals, signs always shown (a difference).
pub fn signed_with_interval(v: f64, [lo, hi]: [f64; 2]) -> String {
    format!("{v:+.3} [{lo:+.3}, {hi:+.3}]")
}

/// ` --NAME V1,V2` as a command line repeats a list flag, or nothing for an empty list.
pub fn list_flag<T: Display>(name: &str, values: &[T]) -> String {
    if values.is_empty() {
        return String::new();
    }
    let joined: Vec<String> = values.iter().map(T::to_string).collect();
    format!(" --{name} {}", joined.join(","))
}

/// Today's date (UTC) as YYYY-MM-DD, for the provenance lines of results.
pub fn today() -> String {
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() / 86_400)
        .unwrap_or(0) as i64;
    civil_date(days)
}

/// The date `days` after 1970-01-01 (Howard Hinnant's civil-from-days).
fn civil_date(days: i64) -> String {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    format!("{:04}-{m:02}-{d:02}", era * 400 + yoe + (m <= 2) as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_markdown_a_line_a_row() {
        let t = Table::new(&["map", "IoU"]).row(["cfar", "0.100"]).row(["deep", "0.200"]);
        assert_eq!(t.to_string(), "| map | IoU |\n|---|---|\n| cfar | 0.100 |\n| deep | 0.200 |\n");
        assert_eq!(Table::new(&["", "mean"]).to_string(), "| | mean |\n|---|---|\n");
    }

    #[test]
    fn dates_and_list_flags_read_as_written() {
        assert_eq!(civil_date(0), "1970-01-01");
        assert_eq!(civil_date(20_810), "2026-12-23");
        assert_eq!(civil_date(11_016), "2000-02-29");
        assert_eq!(list_flag("decay", &[0.05, 0.1]), " --decay 0.05,0.1");
        assert_eq!(list_flag::<f64>("decay", &[]), "");
        assert_eq!(with_interval(0.5, [0.25, 0.75]), "0.500 [0.250, 0.750]");
        assert_eq!(signed_with_interval(0.5, [-0.25, 0.75]), "+0.500 [-0.250, +0.750]");
    }
}
