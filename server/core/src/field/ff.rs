//! The 2020 Omicam field file (`.ff`): a protobuf-wrapped grid of line / no-line cells.
//!
//! Cell `(i, j)` (index `i + length * j`, row 0 at field +y) is sampled at field point
//! `(i - length/2, width/2 - j) * unit`: that is where the 2020 files put their lines (the
//! international outer line's centre is cell 25 and 218, i.e. x = -96.5 and +96.5).

use super::FieldModel;
use prost::Message;

/// The protobuf message of a `.ff` file, exactly as the 2020 system wrote it.
#[derive(Clone, PartialEq, Message)]
pub struct FieldFileMessage {
    /// Centimetres per cell.
    #[prost(int32, tag = "1")]
    pub unit_distance: i32,
    /// Number of cells (length * width).
    #[prost(int32, tag = "2")]
    pub cell_count: i32,
    /// Cells along x.
    #[prost(int32, tag = "3")]
    pub length: i32,
    /// Cells along y.
    #[prost(int32, tag = "4")]
    pub width: i32,
    /// One byte per cell: 255 line, 0 not.
    #[prost(bytes = "vec", tag = "5")]
    pub data: Vec<u8>,
}

/// Why a `.ff` file was refused.
#[derive(Debug, thiserror::Error)]
pub enum FieldFileError {
    /// Not a protobuf `FieldFile`.
    #[error("{path}: not a field file: {reason}")]
    Decode {
        /// File name.
        path: String,
        /// Decoder message.
        reason: String,
    },
    /// A field of the message is inconsistent.
    #[error("{path}: field `{field}` {problem}")]
    Invalid {
        /// File name.
        path: String,
        /// Protobuf field name.
        field: &'static str,
        /// What was expected.
        problem: String,
    },
    /// File I/O failed.
    #[error("{path}: {error}")]
    Io {
        /// File name.
        path: String,
        /// OS error.
        error: std::io::Error,
    },
}

/// A field as a grid of line cells (what a `.ff` file holds).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldGrid {
    /// Centimetres per cell.
    pub unit_cm: u32,
    /// Cells along x.
    pub length: u32,
    /// Cells along y.
    pub width: u32,
    /// `true` for a line cell, index `i + length * j`.
    pub cells: Vec<bool>,
}

impl FieldGrid {
    /// Rasterises a field model: a cell is a line cell when its sample point is on paint.
    pub fn rasterise(field: &FieldModel, unit_cm: u32) -> Self {
        let u = f64::from(unit_cm.max(1));
        let length = (field.board_cm[0] / u).round() as u32;
        let width = (field.board_cm[1] / u).round() as u32;
        let prims = field.primitives();
        let mut cells = vec![false; (length * width) as usize];
        for j in 0..width {
            for i in 0..length {
                let p = Self::cell_point_of(length, width, u, i, j);
                cells[(i + length * j) as usize] =
                    prims.iter().any(|q| q.nearest(p).0 <= q.half_width(field.line_width_cm) + 1e-9);
            }
        }
        FieldGrid { unit_cm: unit_cm.max(1), length, width, cells }
    }

    fn cell_point_of(length: u32, width: u32, u: f64, i: u32, j: u32) -> [f64; 2] {
        [(f64::from(i) - f64::from(length) / 2.0) * u, (f64::from(width) / 2.0 - f64::from(j)) * u]
    }

    /// Field point (cm) where cell `(i, j)` is sampled.
    pub fn cell_point(&self, i: u32, j: u32) -> [f64; 2] {
        Self::cell_point_of(self.length, self.width, f64::from(self.unit_cm), i, j)
    }

    /// Number of line cells.
    pub fn line_cells(&self) -> usize {
        self.cells.iter().filter(|&&c| c).count()
    }

    /// Decodes a `.ff` file's bytes; `path` names it in errors.
    pub fn decode(bytes: &[u8], path: &str) -> Result<Self, FieldFileError> {
        let m = FieldFileMessage::decode(bytes)
            .map_err(|e| FieldFileError::Decode { path: path.into(), reason: e.to_string() })?;
        let bad = |field, problem: String| FieldFileError::Invalid { path: path.into(), field, problem };
        if m.unit_distance <= 0 {
            return Err(bad("unitDistance", format!("is {}, expected a positive number of cm", m.unit_distance)));
        }
        if m.length <= 0 || m.width <= 0 {
            return Err(bad("length", format!("{} x {} cells, expected positive sizes", m.length, m.width)));
        }
        let expected = i64::from(m.length) * i64::from(m.width);
        if i64::from(m.cell_count) != expected {
            return Err(bad("cellCount", format!("is {}, expected length * width = {expected}", m.cell_count)));
        }
        if m.data.len() as i64 != expected {
            return Err(bad("data", format!("holds {} bytes, expected {expected}", m.data.len())));
        }
        if let Some(pos) = m.data.iter().position(|&b| b != 0 && b != 255) {
            return Err(bad("data", format!("byte {pos} is {}, expected 0 or 255", m.data[pos])));
        }
        Ok(FieldGrid {
            unit_cm: m.unit_distance as u32,
            length: m.length as u32,
            width: m.width as u32,
            cells: m.data.iter().map(|&b| b == 255).collect(),
        })
    }

    /// Encodes the grid as a `.ff` file.
    pub fn encode(&self) -> Vec<u8> {
        FieldFileMessage {
            unit_distance: self.unit_cm as i32,
            cell_count: (self.length * self.width) as i32,
            length: self.length as i32,
            width: self.width as i32,
            data: self.cells.iter().map(|&c| if c { 255 } else { 0 }).collect(),
        }
        .encode_to_vec()
    }

    /// Reads a `.ff` file.
    pub fn load(path: &std::path::Path) -> Result<Self, FieldFileError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|error| FieldFileError::Io { path: name.clone(), error })?;
        Self::decode(&bytes, &name)
    }

    /// Writes a `.ff` file atomically (temporary file, fsync, rename).
    pub fn save(&self, path: &std::path::Path) -> Result<(), FieldFileError> {
        crate::atomic_file::write(path, &self.encode())
            .map_err(|error| FieldFileError::Io { path: path.display().to_string(), error })
    }
}

/// How a field model's rasterisation agrees with a grid, cell by cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct GridComparison {
    /// Cells compared.
    pub cells: usize,
    /// Cells where both agree.
    pub agree: usize,
    /// Cells that differ within one cell of a line's edge (rounding of the paint's boundary).
    pub differ_at_edges: usize,
    /// Cells that differ anywhere else (a real disagreement of geometry).
    pub differ_elsewhere: usize,
    /// Line cells in the grid.
    pub grid_line_cells: usize,
    /// Line cells in the model's rasterisation.
    pub model_line_cells: usize,
}

impl FieldGrid {
    /// Compares this grid with `field` rasterised on the same cells.
    pub fn compare(&self, field: &FieldModel) -> GridComparison {
        let ours = FieldGrid::rasterise(field, self.unit_cm);
        let prims = field.primitives();
        let u = f64::from(self.unit_cm);
        let mut c = GridComparison {
            cells: self.cells.len(),
            agree: 0,
            differ_at_edges: 0,
            differ_elsewhere: 0,
            grid_line_cells: self.line_cells(),
            model_line_cells: 0,
        };
        let same_size = ours.length == self.length && ours.width == self.width;
        for j in 0..self.width {
            for i in 0..self.length {
                let k = (i + self.length * j) as usize;
                let theirs = self.cells[k];
                let mine = same_size && ours.cells[k];
                c.model_line_cells += usize::from(mine);
                if mine == theirs {
                    c.agree += 1;
                    continue;
                }
                let p = self.cell_point(i, j);
                let near_edge = prims.iter().any(|q| (q.nearest(p).0 - q.half_width(field.line_width_cm)).abs() <= u);
                if near_edge {
                    c.differ_at_edges += 1;
                } else {
                    c.differ_elsewhere += 1;
                }
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_decode_round_trip() {
        let grid = FieldGrid::rasterise(&FieldModel::preset("australian").unwrap(), 1);
        assert_eq!((grid.length, grid.width), (243, 182));
        let back = FieldGrid::decode(&grid.encode(), "mem").unwrap();
        assert_eq!(back, grid);
    }

    #[test]
    fn inconsistent_files_name_the_field() {
        let mut m = FieldFileMessage { unit_distance: 1, cell_count: 6, length: 3, width: 2, data: vec![0; 6] };
        assert!(FieldGrid::decode(&m.encode_to_vec(), "a.ff").is_ok());
        m.cell_count = 7;
        let e = FieldGrid::decode(&m.encode_to_vec(), "a.ff").unwrap_err().to_string();
        assert!(e.contains("a.ff") && e.contains("cellCount") && e.contains("6"), "{e}");
        m.cell_count = 6;
        m.data[2] = 7;
        let e = FieldGrid::decode(&m.encode_to_vec(), "a.ff").unwrap_err().to_string();
        assert!(e.contains("data") && e.contains("byte 2"), "{e}");
        let e = FieldGrid::decode(b"\xff\xff\xff", "b.ff").unwrap_err().to_string();
        assert!(e.contains("b.ff") && e.contains("not a field file"), "{e}");
    }

    #[test]
    fn line_cells_sit_where_the_2020_files_put_them() {
        let grid = FieldGrid::rasterise(&FieldModel::preset("international").unwrap(), 1);
        let centre_row: Vec<u32> = (0..grid.length).filter(|&i| grid.cells[(i + grid.length * 91) as usize]).collect();
        assert_eq!(centre_row, vec![24, 25, 26, 49, 50, 51, 192, 193, 194, 217, 218, 219]);
    }
}
