//! The markers of a baseline JPEG up to its scan: quantisation and Huffman tables, the frame's
//! size and sampling, the restart interval. What this decoder does not read (progressive,
//! arithmetic, 12-bit, unusual sampling) is `Unsupported`, for the full decoder to take.

use super::entropy::HuffmanTable;

/// Why the baseline decoder did not decode a stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BaselineError {
    /// A valid JPEG this decoder does not read; another decoder can.
    Unsupported(String),
    /// The stream is broken.
    Corrupt(String),
}

/// One colour component of the frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct Component {
    /// Its id in the frame header, matched by the scan header.
    pub id: u8,
    /// Horizontal sampling factor (blocks per MCU across).
    pub h: usize,
    /// Vertical sampling factor.
    pub v: usize,
    /// Quantisation table index.
    pub tq: usize,
    /// DC Huffman table index (from the scan).
    pub td: usize,
    /// AC Huffman table index (from the scan).
    pub ta: usize,
}

/// Everything the scan needs, read from the markers before it.
#[derive(Debug)]
pub struct Header {
    /// Picture width in pixels.
    pub width: usize,
    /// Picture height in pixels.
    pub height: usize,
    /// 1 (grey) or 3 (YCbCr) components, in scan order.
    pub components: Vec<Component>,
    /// Quantisation tables in natural (not zig-zag) order.
    pub quant: [[i32; 64]; 4],
    /// DC Huffman tables.
    pub dc: [Option<HuffmanTable>; 4],
    /// AC Huffman tables.
    pub ac: [Option<HuffmanTable>; 4],
    /// MCUs between restart markers; 0 for none.
    pub restart_interval: usize,
    /// Offset of the first entropy-coded byte.
    pub scan_start: usize,
}

/// Zig-zag position to natural position in an 8x8 block.
pub const ZIGZAG: [usize; 64] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20, 13, 6, 7, 14, 21,
    28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59, 52, 45, 38, 31, 39, 46, 53, 60, 61, 54,
    47, 55, 62, 63,
];

fn corrupt(what: impl Into<String>) -> BaselineError {
    BaselineError::Corrupt(what.into())
}

fn u16_at(bytes: &[u8], at: usize) -> Result<usize, BaselineError> {
    match bytes.get(at..at + 2) {
        Some(b) => Ok(usize::from(u16::from_be_bytes([b[0], b[1]]))),
        None => Err(corrupt(format!("the stream ends inside a marker at byte {at}"))),
    }
}

/// Reads the markers from SOI to the first SOS.
pub fn read(bytes: &[u8], max_side: usize) -> Result<Header, BaselineError> {
    if bytes.get(..2) != Some(&[0xFF, 0xD8]) {
        return Err(corrupt("no JPEG start-of-image marker (FF D8) at byte 0"));
    }
    let mut h = Header {
        width: 0,
        height: 0,
        components: Vec::new(),
        quant: [[0; 64]; 4],
        dc: [None, None, None, None],
        ac: [None, None, None, None],
        restart_interval: 0,
        scan_start: 0,
    };
    let mut quant_set = [false; 4];
    let mut at = 2;
    loop {
        // Markers may be preceded by any number of 0xFF fill bytes.
        while bytes.get(at) == Some(&0xFF) && bytes.get(at + 1) == Some(&0xFF) {
            at += 1;
        }
        match bytes.get(at..at + 2) {
            Some(&[0xFF, _]) => at += 2,
            Some(_) => return Err(corrupt(format!("expected a marker at byte {at}"))),
            None => return Err(corrupt("the stream ends before its scan")),
        }
        let marker = bytes[at - 1];
        // Markers with no length: TEM, RSTn and a repeated SOI.
        if marker == 0x01 || (0xD0..=0xD8).contains(&marker) {
            continue;
        }
        let len = u16_at(bytes, at)?;
        if len < 2 {
            return Err(corrupt(format!("marker FF {marker:02X} has length {len}")));
        }
        let body =
            bytes.get(at + 2..at + len).ok_or_else(|| corrupt(format!("marker FF {marker:02X} runs past the end")))?;
        match marker {
            0xC0 | 0xC1 => read_frame(&mut h, body, max_side)?,
            0xC2 | 0xC3 | 0xC5..=0xC7 | 0xC9..=0xCB | 0xCD..=0xCF => {
                return Err(BaselineError::Unsupported(format!("SOF marker FF {marker:02X} (not baseline Huffman)")));
            }
            0xC4 => read_huffman(&mut h, body)?,
            0xDB => read_quant(&mut h, body, &mut quant_set)?,
            0xDD => h.restart_interval = u16_at(body, 0)?,
            0xDA => {
                read_scan(&mut h, body, &quant_set)?;
                h.scan_start = at + len;
                return Ok(h);
            }
            0xEE if body.starts_with(b"Adobe") && body.get(11) == Some(&0) => {
                return Err(BaselineError::Unsupported(
                    "an Adobe stream with no colour transform (RGB or CMYK)".into(),
                ));
            }
            0xD9 => return Err(corrupt("end of image before any scan")),
            _ => {} // APPn, COM and the rest carry nothing the pixels need.
        }
        at += len;
    }
}

fn read_frame(h: &mut Header, body: &[u8], max_side: usize) -> Result<(), BaselineError> {
    if body.len() < 6 {
        return Err(corrupt("a frame header shorter than 6 bytes"));
    }
    if body[0] != 8 {
        return Err(BaselineError::Unsupported(format!("{}-bit samples", body[0])));
    }
    h.height = u16_at(body, 1)?;
    h.width = u16_at(body, 3)?;
    if h.width == 0 || h.height == 0 {
        return Err(BaselineError::Unsupported("a height of 0 (set by a DNL marker)".into()));
    }
    if h.width > max_side || h.height > max_side {
        return Err(corrupt(format!("{}x{} is larger than {max_side} a side", h.width, h.height)));
    }
    let n = usize::from(body[5]);
    if n != 1 && n != 3 {
        return Err(BaselineError::Unsupported(format!("{n} components")));
    }
    let spec = body.get(6..6 + 3 * n).ok_or_else(|| corrupt("a frame header cut short"))?;
    h.components = spec
        .chunks_exact(3)
        .map(|c| Component {
            id: c[0],
            h: usize::from(c[1] >> 4),
            v: usize::from(c[1] & 15),
            tq: usize::from(c[2] & 3),
            ..Component::default()
        })
        .collect();
    let (luma, chroma) = h.components.split_at(1);
    // Y at 1 or 2 blocks each way, chroma at one: 4:4:4, 4:2:2, 4:4:0 and 4:2:0, what cameras send.
    let usual = (1..=2).contains(&luma[0].h) && (1..=2).contains(&luma[0].v);
    if !usual || chroma.iter().any(|c| c.h != 1 || c.v != 1) || (n == 1 && (luma[0].h, luma[0].v) != (1, 1)) {
        let f: Vec<String> = h.components.iter().map(|c| format!("{}x{}", c.h, c.v)).collect();
        return Err(BaselineError::Unsupported(format!("sampling factors {}", f.join(", "))));
    }
    Ok(())
}

fn read_quant(h: &mut Header, mut body: &[u8], set: &mut [bool; 4]) -> Result<(), BaselineError> {
    while let Some(&pq_tq) = body.first() {
        let (precision, id) = (pq_tq >> 4, usize::from(pq_tq & 15));
        if id > 3 || precision > 1 {
            return Err(corrupt(format!("quantisation table {id} of precision {precision}")));
        }
        let size = 64 << precision;
        let values = body.get(1..1 + size).ok_or_else(|| corrupt("a quantisation table cut short"))?;
        for (k, &natural) in ZIGZAG.iter().enumerate() {
            h.quant[id][natural] = if precision == 0 {
                i32::from(values[k])
            } else {
                i32::from(u16::from_be_bytes([values[2 * k], values[2 * k + 1]]))
            };
        }
        set[id] = true;
        body = &body[1 + size..];
    }
    Ok(())
}

fn read_huffman(h: &mut Header, mut body: &[u8]) -> Result<(), BaselineError> {
    while let Some(&tc_th) = body.first() {
        let (class, id) = (tc_th >> 4, usize::from(tc_th & 15));
        if class > 1 || id > 3 {
            return Err(corrupt(format!("Huffman table class {class} id {id}")));
        }
        let counts: [u8; 16] =
            body.get(1..17).and_then(|c| c.try_into().ok()).ok_or_else(|| corrupt("a Huffman table cut short"))?;
        let total: usize = counts.iter().map(|&c| usize::from(c)).sum();
        let symbols = body.get(17..17 + total).ok_or_else(|| corrupt("a Huffman table's symbols cut short"))?;
        let table = HuffmanTable::new(&counts, symbols).map_err(corrupt)?;
        if class == 0 {
            h.dc[id] = Some(table);
        } else {
            h.ac[id] = Some(table);
        }
        body = &body[17 + total..];
    }
    Ok(())
}

fn read_scan(h: &mut Header, body: &[u8], quant_set: &[bool; 4]) -> Result<(), BaselineError> {
    if h.components.is_empty() {
        return Err(corrupt("a scan before the frame header"));
    }
    let n = usize::from(*body.first().ok_or_else(|| corrupt("an empty scan header"))?);
    if n != h.components.len() {
        return Err(BaselineError::Unsupported(format!(
            "a scan of {n} of the frame's {} components (not interleaved)",
            h.components.len()
        )));
    }
    let spec = body.get(1..1 + 2 * n).ok_or_else(|| corrupt("a scan header cut short"))?;
    // A stream with no Huffman tables at all is a camera's MJPEG frame: the standard's tables.
    if h.dc.iter().chain(&h.ac).all(Option::is_none) {
        use super::standard_tables::{CHROMA_AC, CHROMA_DC, LUMA_AC, LUMA_DC};
        let table = |(counts, symbols): ([u8; 16], &[u8])| HuffmanTable::new(&counts, symbols).map_err(corrupt);
        h.dc[0] = Some(table(LUMA_DC)?);
        h.dc[1] = Some(table(CHROMA_DC)?);
        h.ac[0] = Some(table(LUMA_AC)?);
        h.ac[1] = Some(table(CHROMA_AC)?);
    }
    for (i, s) in spec.chunks_exact(2).enumerate() {
        let c = &mut h.components[i];
        if c.id != s[0] {
            return Err(BaselineError::Unsupported("scan components in another order than the frame's".into()));
        }
        c.td = usize::from(s[1] >> 4);
        c.ta = usize::from(s[1] & 15);
        if c.td > 3 || c.ta > 3 || h.dc[c.td].is_none() || h.ac[c.ta].is_none() {
            return Err(corrupt(format!("component {} uses a Huffman table that was not defined", c.id)));
        }
        if !quant_set[c.tq] {
            return Err(corrupt(format!("component {} uses quantisation table {} that was not defined", c.id, c.tq)));
        }
    }
    Ok(())
}
