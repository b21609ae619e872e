//! JPEG encoding and decoding behind one trait, with a pure-Rust default and an optional
//! libjpeg-turbo backend (cargo feature `turbojpeg`). Baseline streams, what cameras send, are
//! decoded by our own decoder, which can decode a region only; the rest by `zune-jpeg`.

mod entropy;
mod header;
mod idct;
mod scan;
mod standard_tables;

use crate::frame::{CropRect, RgbImage};

/// Why an image could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum JpegError {
    /// The encoder refused the image.
    #[error("JPEG encode failed: {0}")]
    Encode(String),
    /// The bytes are not a JPEG this decoder can read.
    #[error("JPEG decode failed: {0}")]
    Decode(String),
}

/// The largest side of a JPEG the decoder accepts: twice a 4K camera's, so no camera is
/// refused, while a corrupt header cannot make it allocate gigabytes.
pub const MAX_DECODE_SIDE: usize = 8192;

/// A JPEG encoder/decoder pair; implementations must be usable from any thread.
pub trait JpegCodec: Send + Sync {
    /// Short backend name for logs and benches.
    fn name(&self) -> &'static str;
    /// Encodes RGB at `quality` (1-100), 4:2:0 chroma subsampling.
    fn encode(&self, image: &RgbImage, quality: u8) -> Result<Vec<u8>, JpegError>;
    /// Decodes any baseline or progressive JPEG to RGB.
    fn decode(&self, bytes: &[u8]) -> Result<RgbImage, JpegError>;
}

/// Decodes the pixels of `region` of a JPEG into a picture of its full size; outside the region
/// pixels are black, or decoded where the stream is not baseline (then it is decoded whole).
/// Inside the region the pixels are those of [`PureRustJpeg`]'s whole decode, bit for bit.
pub fn decode_region(bytes: &[u8], region: CropRect) -> Result<RgbImage, JpegError> {
    // What our decoder refuses for a region it refuses whole too, at the same byte or before:
    // straight to zune-jpeg.
    scan::decode(bytes, Some(region), MAX_DECODE_SIDE).or_else(|_| decode_zune(bytes))
}

/// Any JPEG, whole: baseline by our decoder, anything else (or anything it refuses) by zune-jpeg.
fn decode_full(bytes: &[u8]) -> Result<RgbImage, JpegError> {
    scan::decode(bytes, None, MAX_DECODE_SIDE).or_else(|_| decode_zune(bytes))
}

/// Any JPEG, whole, by zune-jpeg: the fallback, and the reference our decoder is checked against.
pub fn decode_zune(bytes: &[u8]) -> Result<RgbImage, JpegError> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    // Sizes come from the file: bound them before the decoder allocates for them.
    let opts = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_max_width(MAX_DECODE_SIDE)
        .set_max_height(MAX_DECODE_SIDE);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), opts);
    // zune-jpeg 0.5.15 overflows `dc_prediction * qt_table[0]` on crafted tables: a wrap in
    // release builds, a panic where overflow is checked. Any panic of it is this stream's error,
    // not the frame thread's end: its state is local and dropped with the decoder.
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| dec.decode())).map_err(|panic| {
        JpegError::Decode(format!("the decoder panicked on this stream: {}", crate::panic_text(&*panic)))
    })?;
    let pixels = decoded.map_err(|e| JpegError::Decode(e.to_string()))?;
    let (w, h) = dec.dimensions().ok_or_else(|| JpegError::Decode("no dimensions after decode".into()))?;
    RgbImage::from_raw(w as u32, h as u32, pixels)
        .ok_or_else(|| JpegError::Decode(format!("decoder returned a buffer that is not {w}x{h} RGB")))
}

/// Pure Rust: `jpeg-encoder` (with SIMD) to encode; our baseline decoder, with `zune-jpeg` for
/// other streams, to decode. Needs no system library.
#[derive(Debug, Default, Clone, Copy)]
pub struct PureRustJpeg;

impl JpegCodec for PureRustJpeg {
    fn name(&self) -> &'static str {
        "pure-rust"
    }

    fn encode(&self, image: &RgbImage, quality: u8) -> Result<Vec<u8>, JpegError> {
        let w = u16::try_from(image.width).map_err(|_| JpegError::Encode(format!("width {} > 65535", image.width)))?;
        let h =
            u16::try_from(image.height).map_err(|_| JpegError::Encode(format!("height {} > 65535", image.height)))?;
        let mut out = Vec::with_capacity(image.data.len() / 10);
        let mut enc = jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100));
        enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_0);
        enc.encode(&image.data, w, h, jpeg_encoder::ColorType::Rgb).map_err(|e| JpegError::Encode(e.to_string()))?;
        Ok(out)
    }

    fn decode(&self, bytes: &[u8]) -> Result<RgbImage, JpegError> {
        decode_full(bytes)
    }
}

/// libjpeg-turbo through the `turbojpeg` crate (feature `turbojpeg`).
#[cfg(feature = "turbojpeg")]
#[derive(Debug, Default, Clone, Copy)]
pub struct TurboJpeg;

#[cfg(feature = "turbojpeg")]
impl JpegCodec for TurboJpeg {
    fn name(&self) -> &'static str {
        "turbojpeg"
    }

    fn encode(&self, image: &RgbImage, quality: u8) -> Result<Vec<u8>, JpegError> {
        let img = turbojpeg::Image {
            pixels: image.data.as_slice(),
            width: image.width as usize,
            pitch: image.width as usize * 3,
            height: image.height as usize,
            format: turbojpeg::PixelFormat::RGB,
        };
        let buf = turbojpeg::compress(img, i32::from(quality.clamp(1, 100)), turbojpeg::Subsamp::Sub2x2)
            .map_err(|e| JpegError::Encode(e.to_string()))?;
        Ok(buf.to_vec())
    }

    fn decode(&self, bytes: &[u8]) -> Result<RgbImage, JpegError> {
        let header = turbojpeg::read_header(bytes).map_err(|e| JpegError::Decode(e.to_string()))?;
        if header.width > MAX_DECODE_SIDE || header.height > MAX_DECODE_SIDE {
            return Err(JpegError::Decode(format!(
                "{}x{} is larger than {MAX_DECODE_SIDE} a side",
                header.width, header.height
            )));
        }
        let img =
            turbojpeg::decompress(bytes, turbojpeg::PixelFormat::RGB).map_err(|e| JpegError::Decode(e.to_string()))?;
        let (w, h) = (img.width as u32, img.height as u32);
        // turbojpeg pads rows to `pitch`; repack tightly.
        let mut data = Vec::with_capacity(img.width * img.height * 3);
        for row in img.pixels.chunks(img.pitch).take(img.height) {
            data.extend_from_slice(&row[..img.width * 3]);
        }
        RgbImage::from_raw(w, h, data).ok_or_else(|| JpegError::Decode("bad turbojpeg buffer".into()))
    }
}

/// The fastest backend compiled into this build.
pub fn default_codec() -> &'static dyn JpegCodec {
    #[cfg(feature = "turbojpeg")]
    {
        &TurboJpeg
    }
    #[cfg(not(feature = "turbojpeg"))]
    {
        &PureRustJpeg
    }
}

/// Every backend compiled into this build, for benches and cross-checks.
pub fn all_codecs() -> Vec<&'static dyn JpegCodec> {
    #[allow(unused_mut)]
    let mut v: Vec<&'static dyn JpegCodec> = vec![&PureRustJpeg];
    #[cfg(feature = "turbojpeg")]
    v.push(&TurboJpeg);
    v
}

/// Peak signal-to-noise ratio in dB between two same-sized images (`inf` when identical).
pub fn psnr(a: &RgbImage, b: &RgbImage) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height), "psnr needs equal sizes");
    let se: f64 = a.data.iter().zip(&b.data).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
    let mse = se / a.data.len() as f64;
    if mse == 0.0 { f64::INFINITY } else { 10.0 * (255.0f64 * 255.0 / mse).log10() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `camera_jpeg` fuzz target's find: quantisation and DC codes that overflow zune-jpeg's
    /// dequantisation. Checked arithmetic (this build) panicked the caller; now it is an error.
    /// Our baseline decoder wraps instead, and decodes it to noise.
    #[test]
    fn a_stream_that_overflows_the_pure_rust_decoder_is_an_error_not_a_panic() {
        let stream = include_bytes!("../../testdata/zune_dc_overflow.jpg");
        let result = decode_zune(stream);
        if cfg!(debug_assertions) {
            assert!(matches!(&result, Err(JpegError::Decode(m)) if m.contains("panicked")), "{result:?}");
        }
        let ours = PureRustJpeg.decode(stream);
        assert!(ours.is_ok() || matches!(ours, Err(JpegError::Decode(_))), "{ours:?}");
        // The next stream decodes as ever.
        let jpeg = PureRustJpeg.encode(&card(64, 48), 90).expect("encodes");
        assert_eq!(PureRustJpeg.decode(&jpeg).expect("decodes").width, 64);
    }

    /// A smooth test card with edges, like a camera frame (pure noise is not JPEG's domain).
    fn card(w: u32, h: u32) -> RgbImage {
        let mut img = RgbImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                let block = ((x / 40) + (y / 40)) % 2 == 0;
                img.data[i] = (x * 255 / w) as u8;
                img.data[i + 1] = if block { 200 } else { 60 };
                img.data[i + 2] = (y * 255 / h) as u8;
            }
        }
        img
    }

    #[test]
    fn every_backend_round_trips_dimensions_and_quality() {
        let img = card(791, 711);
        for codec in all_codecs() {
            let bytes = codec.encode(&img, 80).unwrap();
            assert_eq!(&bytes[..2], &[0xFF, 0xD8], "{}: not a JPEG SOI", codec.name());
            // Decode with every backend, so each can read the other's output.
            for dec in all_codecs() {
                let back = dec.decode(&bytes).unwrap();
                assert_eq!((back.width, back.height), (791, 711), "{} -> {}", codec.name(), dec.name());
                let p = psnr(&img, &back);
                assert!(p > 30.0, "{} -> {}: PSNR {p:.1} dB below 30", codec.name(), dec.name());
            }
        }
    }

    #[test]
    fn lower_quality_gives_smaller_files() {
        let img = card(320, 240);
        let c = default_codec();
        assert!(c.encode(&img, 30).unwrap().len() < c.encode(&img, 95).unwrap().len());
    }

    #[test]
    fn a_header_claiming_a_huge_picture_is_refused_before_decoding() {
        let mut bytes = default_codec().encode(&card(16, 16), 80).unwrap();
        let sof = bytes.windows(2).position(|w| w == [0xFF, 0xC0]).expect("a baseline SOF0 marker");
        // SOF0: marker, length (2), precision (1), height (2), width (2).
        bytes[sof + 5..sof + 9].copy_from_slice(&[0x4E, 0x20, 0x4E, 0x20]); // 20000 x 20000
        for codec in all_codecs() {
            let err = codec.decode(&bytes).unwrap_err();
            assert!(matches!(err, JpegError::Decode(_)), "{}: {err}", codec.name());
            assert!(err.to_string().contains("8192"), "{}: refused for its size, not else: {err}", codec.name());
        }
    }

    #[test]
    fn garbage_is_a_decode_error() {
        for codec in all_codecs() {
            let err = codec.decode(b"definitely not a jpeg").unwrap_err();
            assert!(matches!(err, JpegError::Decode(_)), "{}", codec.name());
        }
    }
}
