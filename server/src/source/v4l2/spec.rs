//! The `v4l2:` source's text: a device node and what to ask it for.

use std::path::PathBuf;
use std::str::FromStr;

/// The pixel formats the source reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// Motion JPEG: the camera compresses, the bytes go to the stream and recordings as they are.
    Mjpeg,
    /// Packed 4:2:2 YUV, what most cameras give uncompressed.
    Yuyv,
}

impl PixelFormat {
    /// The V4L2 four-character code.
    pub fn fourcc(self) -> u32 {
        match self {
            PixelFormat::Mjpeg => super::sys::fourcc(b"MJPG"),
            PixelFormat::Yuyv => super::sys::fourcc(b"YUYV"),
        }
    }

    /// The format with this code, when the source reads it.
    pub fn from_fourcc(code: u32) -> Option<Self> {
        [PixelFormat::Mjpeg, PixelFormat::Yuyv].into_iter().find(|f| f.fourcc() == code)
    }
}

impl std::fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PixelFormat::Mjpeg => "mjpeg",
            PixelFormat::Yuyv => "yuyv",
        })
    }
}

/// `PATH[?width=W&height=H&fps=F&format=mjpeg|yuyv]`; by default 1280x720 MJPEG at 60 fps, the
/// 2020 robot's camera mode.
#[derive(Debug, Clone, PartialEq)]
pub struct V4l2Spec {
    /// Device node (`/dev/video0`).
    pub path: PathBuf,
    /// Width asked for.
    pub width: u32,
    /// Height asked for.
    pub height: u32,
    /// Frame rate asked for.
    pub fps: f64,
    /// Pixel format asked for.
    pub format: PixelFormat,
}

impl FromStr for V4l2Spec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (path, query) = s.split_once('?').unwrap_or((s, ""));
        if path.is_empty() {
            return Err("a device path, as in v4l2:/dev/video0".into());
        }
        let mut spec = V4l2Spec { path: path.into(), width: 1280, height: 720, fps: 60.0, format: PixelFormat::Mjpeg };
        for pair in query.split('&').filter(|p| !p.is_empty()) {
            let (key, value) = pair.split_once('=').ok_or_else(|| format!("`{pair}` is not KEY=VALUE"))?;
            let side = |v: &str| match v.parse::<u32>() {
                Ok(n) if (16..=8192).contains(&n) => Ok(n),
                _ => Err(format!("{key}={v}: expected a whole number of pixels from 16 to 8192")),
            };
            match key {
                "width" => spec.width = side(value)?,
                "height" => spec.height = side(value)?,
                "fps" => {
                    spec.fps = match value.parse::<f64>() {
                        Ok(f) if (1.0..=1000.0).contains(&f) => f,
                        _ => return Err(format!("fps={value}: expected a rate from 1 to 1000")),
                    }
                }
                "format" => {
                    spec.format = match value.to_ascii_lowercase().as_str() {
                        "mjpeg" | "mjpg" => PixelFormat::Mjpeg,
                        "yuyv" => PixelFormat::Yuyv,
                        _ => return Err(format!("format={value}: expected mjpeg or yuyv")),
                    }
                }
                _ => return Err(format!("unknown option `{key}`: expected width, height, fps or format")),
            }
        }
        Ok(spec)
    }
}

impl std::fmt::Display for V4l2Spec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}?width={}&height={}&fps={}&format={}",
            self.path.display(),
            self.width,
            self.height,
            self.fps,
            self.format
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_options_and_names_what_is_wrong() {
        let s: V4l2Spec = "/dev/video2?width=640&height=480&fps=30&format=yuyv".parse().unwrap();
        assert_eq!((s.width, s.height, s.fps, s.format), (640, 480, 30.0, PixelFormat::Yuyv));
        let d: V4l2Spec = "/dev/video0".parse().unwrap();
        assert_eq!((d.width, d.height, d.fps, d.format), (1280, 720, 60.0, PixelFormat::Mjpeg));
        assert_eq!(d.to_string().parse::<V4l2Spec>().unwrap(), d, "round trip");
        for (bad, says) in [
            ("/dev/video0?width=0", "width=0"),
            ("/dev/video0?fps=1e9", "fps=1e9"),
            ("/dev/video0?format=h264", "format=h264"),
            ("/dev/video0?exposure=3", "unknown option `exposure`"),
            ("/dev/video0?width", "not KEY=VALUE"),
            ("?width=640", "device path"),
        ] {
            let e = bad.parse::<V4l2Spec>().unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
