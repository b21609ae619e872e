//! Calibration points as the 2020 Omicontrol saved them: a CSV with the header
//! `Pixel dist,Real dist` and one `radius_px,distance_cm` row per clicked tape mark.

use std::path::{Path, PathBuf};

/// The header the 2020 tool wrote and this one writes.
pub const HEADER: &str = "Pixel dist,Real dist";

/// The column names, in order, for error messages.
const COLUMNS: [&str; 2] = ["Pixel dist", "Real dist"];

/// One calibration point: a mark seen at `radius_px` from the mirror centre lies `distance_cm`
/// from the robot.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalPoint {
    /// Pixel distance from the mirror centre.
    pub radius_px: f64,
    /// Ground distance from the robot, cm.
    pub distance_cm: f64,
}

/// Why a calibration CSV could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PointsError {
    /// The file could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// File path.
        path: PathBuf,
        /// OS error.
        error: std::io::Error,
    },
    /// The first line is not the expected header.
    #[error("{path}:1: expected the header `{HEADER}`, found `{found}`")]
    Header {
        /// File path (or a name for text not from a file).
        path: String,
        /// The first line as found.
        found: String,
    },
    /// A row does not have two cells.
    #[error("{path}:{line}: expected 2 cells (`{HEADER}`), found {found}")]
    Cells {
        /// File path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// Number of cells found.
        found: usize,
    },
    /// A cell is not a number.
    #[error("{path}:{line}: column `{column}`: expected a number, found `{text}`")]
    NotNumber {
        /// File path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// Column name from the header.
        column: &'static str,
        /// The cell's text.
        text: String,
    },
    /// A cell is a number but not finite (`inf`, `NaN`).
    #[error("{path}:{line}: column `{column}`: expected a finite number, found `{text}`")]
    NotFinite {
        /// File path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// Column name from the header.
        column: &'static str,
        /// The cell's text.
        text: String,
    },
    /// Fewer rows than any model can be fitted to.
    #[error("{path}: expected at least {needed} points, found {found}")]
    TooFew {
        /// File path.
        path: String,
        /// Points needed.
        needed: usize,
        /// Points found.
        found: usize,
    },
    /// More rows than a calibration holds (a tape every 5 cm on eight rays is about 500).
    #[error("{path}:{line}: expected at most {MAX_POINTS} points; is this a calibration CSV?")]
    TooMany {
        /// File path.
        path: String,
        /// The line of the first point past the limit.
        line: usize,
    },
}

/// Fewest points a file may hold: two determine the simplest models (exp, tan, a line).
pub const MIN_POINTS: usize = 2;
/// Most points a file may hold.
pub const MAX_POINTS: usize = 10_000;

/// Parses CSV text; `name` (a path) is used in error messages. Whitespace around cells, CRLF line
/// ends, a UTF-8 byte-order mark and blank lines are tolerated.
pub fn parse(text: &str, name: &str) -> Result<Vec<CalPoint>, PointsError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate();
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let cells: Vec<&str> = header.split(',').map(str::trim).collect();
    if cells != COLUMNS {
        return Err(PointsError::Header { path: name.to_string(), found: header.to_string() });
    }
    let mut out = Vec::new();
    for (i, line) in lines {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        if out.len() == MAX_POINTS {
            return Err(PointsError::TooMany { path: name.to_string(), line: line_no });
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != 2 {
            return Err(PointsError::Cells { path: name.to_string(), line: line_no, found: cells.len() });
        }
        let mut v = [0.0; 2];
        for (k, cell) in cells.iter().enumerate() {
            let x: f64 = cell.parse().map_err(|_| PointsError::NotNumber {
                path: name.to_string(),
                line: line_no,
                column: COLUMNS[k],
                text: (*cell).to_string(),
            })?;
            if !x.is_finite() {
                return Err(PointsError::NotFinite {
                    path: name.to_string(),
                    line: line_no,
                    column: COLUMNS[k],
                    text: (*cell).to_string(),
                });
            }
            v[k] = x;
        }
        out.push(CalPoint { radius_px: v[0], distance_cm: v[1] });
    }
    if out.len() < MIN_POINTS {
        return Err(PointsError::TooFew { path: name.to_string(), needed: MIN_POINTS, found: out.len() });
    }
    Ok(out)
}

/// Reads a calibration CSV file.
pub fn load(path: &Path) -> Result<Vec<CalPoint>, PointsError> {
    let text = std::fs::read_to_string(path).map_err(|error| PointsError::Io { path: path.to_path_buf(), error })?;
    parse(&text, &path.display().to_string())
}

/// The CSV text of `points`, header first, LF line ends, shortest round-trip numbers.
pub fn to_csv(points: &[CalPoint]) -> String {
    let mut s = format!("{HEADER}\n");
    for p in points {
        s.push_str(&format!("{:?},{:?}\n", p.radius_px, p.distance_cm));
    }
    s
}

/// Writes a calibration CSV atomically (a crash leaves the old file or the new one).
pub fn save(path: &Path, points: &[CalPoint]) -> Result<(), PointsError> {
    crate::atomic_file::write(path, to_csv(points).as_bytes())
        .map_err(|error| PointsError::Io { path: path.to_path_buf(), error })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_crlf_whitespace_and_trailing_blank_lines() {
        let text = "Pixel dist , Real dist\r\n 109.5 ,5.0\r\n133.25,10\r\n\r\n\r\n";
        let p = parse(text, "m.csv").unwrap();
        assert_eq!(
            p,
            vec![CalPoint { radius_px: 109.5, distance_cm: 5.0 }, CalPoint { radius_px: 133.25, distance_cm: 10.0 }]
        );
    }

    #[test]
    fn writes_what_it_reads() {
        let p = vec![
            CalPoint { radius_px: 109.59242674564699, distance_cm: 5.0 },
            CalPoint { radius_px: 271.8942809255098, distance_cm: 60.0 },
        ];
        let text = to_csv(&p);
        assert!(text.starts_with("Pixel dist,Real dist\n109.59242674564699,5.0\n"), "{text}");
        assert_eq!(parse(&text, "x").unwrap(), p);
    }

    #[test]
    fn errors_name_the_file_line_column_and_text() {
        let e = parse("Pixel,Real\n1,2\n", "m.csv").unwrap_err().to_string();
        assert_eq!(e, "m.csv:1: expected the header `Pixel dist,Real dist`, found `Pixel,Real`");
        let e = parse("Pixel dist,Real dist\n1,2\n3,abc\n", "m.csv").unwrap_err().to_string();
        assert_eq!(e, "m.csv:3: column `Real dist`: expected a number, found `abc`");
        let e = parse("Pixel dist,Real dist\n1,2\nx1,4\n", "m.csv").unwrap_err().to_string();
        assert_eq!(e, "m.csv:3: column `Pixel dist`: expected a number, found `x1`");
        let e = parse("Pixel dist,Real dist\n1,2\ninf,4\n", "m.csv").unwrap_err().to_string();
        assert_eq!(e, "m.csv:3: column `Pixel dist`: expected a finite number, found `inf`");
        let e = parse("Pixel dist,Real dist\n1,2\n", "m.csv").unwrap_err().to_string();
        assert_eq!(e, "m.csv: expected at least 2 points, found 1");
        let e = parse("Pixel dist,Real dist\n1,2,3\n", "m.csv").unwrap_err().to_string();
        assert!(e.starts_with("m.csv:2: expected 2 cells"), "{e}");
        let e = parse("", "m.csv").unwrap_err().to_string();
        assert!(e.contains("expected the header"), "{e}");
        let many = format!("{HEADER}\n{}", "1,2\n".repeat(MAX_POINTS + 1));
        let e = parse(&many, "m.csv").unwrap_err().to_string();
        assert_eq!(
            e,
            format!("m.csv:{}: expected at most {MAX_POINTS} points; is this a calibration CSV?", MAX_POINTS + 2)
        );
        assert_eq!(parse(&format!("{HEADER}\n{}", "1,2\n".repeat(MAX_POINTS)), "m.csv").unwrap().len(), MAX_POINTS);
    }
}
