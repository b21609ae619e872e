//! The robot's camera through Video4Linux2: `v4l2:/dev/videoN[?width=W&height=H&fps=F&format=mjpeg|yuyv]`.
//!
//! The kernel interface is called directly (`sys`, checked against `linux/videodev2.h`) rather
//! than through the `v4l` crate, whose bindings are generated at build time by bindgen and so
//! need libclang on every machine that builds the server. Memory-mapped streaming with four
//! buffers; every read takes the newest frame ready and gives older ones back unread.

mod device;
mod spec;
mod sys;
mod yuyv;

use std::path::Path;
use std::time::{Duration, Instant};

pub use device::{ControlInfo, Device, FormatInfo, Identity, SizeInfo, Stream, control_key};
pub use spec::{PixelFormat, V4l2Spec};
pub use yuyv::yuyv_to_rgb;

use super::{CameraControls, FrameSource, RETRY, SourceError};
use crate::frame::{EncodedImage, RgbImage};

/// How long a read waits for the camera before it counts as a failed frame.
const FRAME_WAIT: Duration = Duration::from_secs(1);
/// Reads in a row that time out before the device is closed and opened again.
const STALLS_BEFORE_REOPEN: u32 = 3;

/// A V4L2 capture device, streaming.
pub struct V4l2Source {
    spec: V4l2Spec,
    identity: Identity,
    stream: Option<Stream>,
    format: sys::PixFormat,
    fps: f64,
    controls: Vec<ControlInfo>,
    last: Option<EncodedImage>,
    /// The part of its MJPEG frames to decode (the crop); `None`: all.
    region: Option<crate::frame::CropRect>,
    /// The part of the frame last returned that was decoded.
    decoded: Option<crate::frame::CropRect>,
    last_monotonic_us: Option<i64>,
    stalls: u32,
    lost: Option<(Instant, String)>,
    /// Values set on the device, so a controller's step sets only the exposure (each set is a
    /// USB control transfer on a UVC camera).
    applied: std::collections::HashMap<String, i64>,
}

/// One device as `omicam cameras` lists it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CameraListing {
    /// Device node.
    pub path: String,
    /// Who it is, when it answered.
    pub identity: Option<Identity>,
    /// Why it could not be read.
    pub error: Option<String>,
    /// Capture formats, sizes and rates.
    pub formats: Vec<FormatInfo>,
    /// Controls with their ranges and values.
    pub controls: Vec<ControlInfo>,
}

/// Every `/dev/video*` node, in numeric order, with what each offers; empty on a machine with
/// none.
pub fn list_cameras(dev: &Path) -> Vec<CameraListing> {
    let mut nodes: Vec<(u32, std::path::PathBuf)> = std::fs::read_dir(dev)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let n = name.strip_prefix("video")?.parse().ok()?;
            Some((n, e.path()))
        })
        .collect();
    nodes.sort();
    nodes
        .into_iter()
        .map(|(_, path)| {
            let shown = path.display().to_string();
            match Device::open(&path).and_then(|d| d.identity().map(|id| (d, id))) {
                Ok((d, id)) => {
                    let (formats, controls) = if id.capture { (d.formats(), d.controls()) } else { Default::default() };
                    CameraListing { path: shown, identity: Some(id), error: None, formats, controls }
                }
                Err(e) => CameraListing {
                    path: shown,
                    identity: None,
                    error: Some(open_hint(&e)),
                    formats: Vec::new(),
                    controls: Vec::new(),
                },
            }
        })
        .collect()
}

/// An open error, with the usual remedy for a permission problem.
fn open_hint(e: &std::io::Error) -> String {
    if e.kind() == std::io::ErrorKind::PermissionDenied {
        format!("{e} (add the user to the `video` group)")
    } else {
        e.to_string()
    }
}

impl V4l2Source {
    /// Opens the device, negotiates the format, size and rate (logging what it gave) and starts
    /// streaming. A node that does not exist is [`SourceError::Read`] with `NotFound`, which the
    /// server waits for.
    pub fn open(spec: &V4l2Spec) -> Result<Self, SourceError> {
        let path = spec.path.clone();
        let fail = |what: &str, e: std::io::Error| {
            SourceError::Camera(format!("{}: {what}: {}", path.display(), open_hint(&e)))
        };
        let device = Device::open(&path).map_err(|error| match error.kind() {
            std::io::ErrorKind::NotFound => SourceError::Read { path: path.clone(), error },
            _ => fail("cannot open", error),
        })?;
        let identity = device.identity().map_err(|e| fail("cannot ask what it is", e))?;
        if !identity.capture || !identity.streaming {
            return Err(SourceError::Camera(format!(
                "{} is `{}` ({}) but does not stream video (a UVC camera's second node carries metadata: \
                 `omicam cameras` lists which node captures)",
                path.display(),
                identity.card,
                identity.driver
            )));
        }
        let asked = spec.format.fourcc();
        let format = device.set_format(spec.width, spec.height, asked).map_err(|e| fail("cannot set the format", e))?;
        let given = PixelFormat::from_fourcc(format.pixelformat).ok_or_else(|| {
            let offered: Vec<String> = device.formats().iter().map(|f| f.fourcc.clone()).collect();
            SourceError::Camera(format!(
                "{}: asked for {}, the driver gave {}; this source reads MJPG and YUYV (it offers {})",
                path.display(),
                spec.format,
                sys::fourcc_text(format.pixelformat),
                offered.join(", ")
            ))
        })?;
        let fps = device.set_fps(spec.fps).ok().flatten().unwrap_or(spec.fps);
        let controls = device.controls();
        tracing::info!(
            "{}: `{}` ({}) gives {}x{} {} at {fps:.2} fps (asked for {}x{} {} at {} fps)",
            path.display(),
            identity.card,
            identity.driver,
            format.width,
            format.height,
            given,
            spec.width,
            spec.height,
            spec.format,
            spec.fps
        );
        let stream = Stream::start(device, 4).map_err(|e| fail("cannot start streaming", e))?;
        Ok(V4l2Source {
            spec: V4l2Spec { format: given, ..spec.clone() },
            identity,
            stream: Some(stream),
            format,
            fps,
            controls,
            last: None,
            region: None,
            decoded: None,
            last_monotonic_us: None,
            stalls: 0,
            lost: None,
            applied: Default::default(),
        })
    }

    fn lose(&mut self, why: String) -> SourceError {
        self.stream = None;
        let text = format!("{} went away: {why}; trying it again every second", self.spec.path.display());
        self.lost = Some((Instant::now(), why));
        SourceError::Unavailable(text)
    }

    fn decode(&mut self, bytes: Vec<u8>) -> Result<RgbImage, SourceError> {
        let path = &self.spec.path;
        match self.spec.format {
            PixelFormat::Mjpeg => {
                let Some(format) = crate::frame::ImageFormat::sniff(&bytes) else {
                    let start = &bytes[..bytes.len().min(4)];
                    let reason = format!("an MJPEG frame that is not a JPEG (it starts {start:02X?}, not FF D8)");
                    return Err(SourceError::Decode { path: path.clone(), reason });
                };
                let picture = EncodedImage { format, bytes: bytes.into() };
                let undecoded = super::Undecoded { picture, origin: path.clone() };
                let image = undecoded.decode_for(self.region)?;
                self.decoded = undecoded.part_decoded(self.region);
                self.last = Some(undecoded.picture);
                Ok(image)
            }
            PixelFormat::Yuyv => {
                self.last = None;
                self.decoded = None;
                let (w, h) = (self.format.width, self.format.height);
                yuyv_to_rgb(&bytes, w, h, self.format.bytesperline as usize).ok_or_else(|| SourceError::Decode {
                    path: path.clone(),
                    reason: format!("a YUYV frame of {} bytes is short of {w}x{h}", bytes.len()),
                })
            }
        }
    }

    /// The device's control named `key`.
    fn control_named(&self, key: &str) -> Option<&ControlInfo> {
        self.controls.iter().find(|c| c.key == key)
    }
}

impl FrameSource for V4l2Source {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        let Some(stream) = self.stream.as_mut() else {
            // Lost: a short rest, so the frame loop does not spin while the device is away.
            std::thread::sleep(Duration::from_millis(50));
            let why = self.lost.as_ref().map_or_else(String::new, |(_, w)| w.clone());
            return Err(SourceError::Unavailable(format!("{} is away: {why}", self.spec.path.display())));
        };
        match stream.newest(FRAME_WAIT) {
            Ok(Some(frame)) => {
                self.stalls = 0;
                if frame.skipped > 0 {
                    tracing::debug!(
                        "{}: {} older frames dropped for the newest",
                        self.spec.path.display(),
                        frame.skipped
                    );
                }
                self.last_monotonic_us = frame.monotonic_us;
                self.decode(frame.bytes)
            }
            Ok(None) => {
                self.stalls += 1;
                if self.stalls >= STALLS_BEFORE_REOPEN {
                    return Err(self.lose(format!("no frame for {} s", self.stalls)));
                }
                Err(SourceError::Unavailable(format!("no frame from {} within 1 s", self.spec.path.display())))
            }
            Err(e) => Err(self.lose(e.to_string())),
        }
    }

    fn next_input(&mut self, frame_number: u64) -> Result<crate::core::FrameInput, SourceError> {
        let image = self.next_frame()?;
        // The driver's stamp (when the frame was exposed), carried into wall-clock time.
        let now = crate::core::now_us();
        let capture_us = match self.last_monotonic_us {
            Some(t) => now.saturating_sub((device::monotonic_now_us() - t).max(0) as u64),
            None => now,
        };
        Ok(crate::core::FrameInput {
            encoded: self.encoded(),
            decoded: self.decoded,
            ..crate::core::FrameInput::new(image, frame_number, capture_us)
        })
    }

    fn set_decode_region(&mut self, region: Option<crate::frame::CropRect>) {
        self.region = region;
    }

    fn fps(&self) -> f64 {
        self.fps
    }

    fn period(&self) -> Option<Duration> {
        // The camera paces the loop: a read waits for its next frame.
        Some(Duration::ZERO)
    }

    fn describe(&self) -> String {
        format!(
            "`{}` at {}: {}x{} {} at {:.0} fps",
            self.identity.card,
            self.spec.path.display(),
            self.format.width,
            self.format.height,
            self.spec.format,
            self.fps
        )
    }

    fn encoded(&self) -> Option<EncodedImage> {
        self.last.clone()
    }

    fn set_controls(&mut self, controls: &CameraControls) -> Result<(), String> {
        let Some(stream) = self.stream.as_ref() else {
            return Err(format!("{} is away: its controls are set when it is back", self.spec.path.display()));
        };
        let device = stream.device();
        let mut problems = Vec::new();
        for (key, value) in plan_controls(controls, &self.controls) {
            let Some(c) = self.control_named(&key) else {
                let known: Vec<&str> = self.controls.iter().map(|c| c.key.as_str()).collect();
                problems.push(format!("no control `{key}` (it has {})", known.join(", ")));
                continue;
            };
            let v = value.clamp(c.min, c.max).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
            if self.applied.get(&key) == Some(&i64::from(v)) {
                continue;
            }
            match device.set_control(c.id, v) {
                Ok(()) => {
                    self.applied.insert(key, i64::from(v));
                }
                Err(e) => problems.push(format!("{key} = {v}: {e}")),
            }
        }
        if problems.is_empty() { Ok(()) } else { Err(problems.join("; ")) }
    }

    fn device_controls(&self) -> Vec<omicam_protocol::pb::CameraControl> {
        wire_controls(&self.controls, &self.applied)
    }

    fn replacement(&mut self) -> Option<Box<dyn FrameSource>> {
        let (since, _) = self.lost.as_ref()?;
        if since.elapsed() < RETRY {
            return None;
        }
        match V4l2Source::open(&self.spec) {
            Ok(source) => {
                tracing::info!("{} is back: {}", self.spec.path.display(), source.describe());
                Some(Box::new(source))
            }
            Err(e) => {
                self.lost = Some((Instant::now(), e.to_string()));
                None
            }
        }
    }
}

/// The V4L2 controls, by key and value, that put `controls` on a device with `available`:
/// exposure and gain are relative to the device's defaults, a white balance of 0 is the
/// camera's automatic one, and named controls follow as given. With nominal exposure and no
/// controller running, the device's automatic exposure goes back to its default mode. The
/// standard controls are found by id: drivers and kernels name them differently.
pub fn plan_controls(controls: &CameraControls, available: &[ControlInfo]) -> Vec<(String, i64)> {
    let find = |id: u32| available.iter().find(|c| c.id == id);
    let mut out = Vec::new();
    let auto_exposure = find(sys::CID_EXPOSURE_AUTO);
    if controls.manual_exposure || controls.exposure != 1.0 {
        if let Some(c) = auto_exposure {
            out.push((c.key.clone(), i64::from(sys::EXPOSURE_MANUAL)));
        }
        if let Some(c) = find(sys::CID_EXPOSURE_ABSOLUTE) {
            out.push((c.key.clone(), scaled(c, controls.exposure)));
        }
    } else if let Some(c) = auto_exposure {
        out.push((c.key.clone(), c.default));
    }
    if let Some(c) = find(sys::CID_GAIN) {
        out.push((c.key.clone(), scaled(c, controls.gain)));
    }
    let auto_wb = find(sys::CID_AUTO_WHITE_BALANCE);
    if controls.white_balance_k > 0.0 {
        if let Some(c) = auto_wb {
            out.push((c.key.clone(), 0));
        }
        if let Some(c) = find(sys::CID_WHITE_BALANCE_TEMPERATURE) {
            out.push((c.key.clone(), controls.white_balance_k.round() as i64));
        }
    } else if let Some(c) = auto_wb {
        out.push((c.key.clone(), 1));
    }
    out.extend(controls.named.iter().cloned());
    out
}

/// `factor` times the control's default (from its minimum when the default is 0), within range.
fn scaled(c: &ControlInfo, factor: f64) -> i64 {
    let base = if c.default > 0 { c.default as f64 } else { c.min.max(1) as f64 };
    ((base * factor).round() as i64).clamp(c.min, c.max)
}

/// A device's controls as every frame carries them: each at the value this server set, else the
/// value the driver reported, else its default.
fn wire_controls(
    controls: &[ControlInfo],
    applied: &std::collections::HashMap<String, i64>,
) -> Vec<omicam_protocol::pb::CameraControl> {
    controls
        .iter()
        .map(|c| omicam_protocol::pb::CameraControl {
            key: c.key.clone(),
            name: c.name.clone(),
            kind: c.kind.to_string(),
            min: c.min,
            max: c.max,
            step: c.step,
            default_value: c.default,
            value: applied.get(&c.key).copied().or(c.value).unwrap_or(c.default),
            inactive: c.inactive,
            menu_values: c.menu.iter().map(|(v, _)| *v).collect(),
            menu_names: c.menu.iter().map(|(_, n)| n.clone()).collect(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn control(key: &str, id: u32, min: i64, max: i64, default: i64) -> ControlInfo {
        ControlInfo {
            key: key.into(),
            name: key.into(),
            id,
            kind: "int",
            min,
            max,
            step: 1,
            default,
            value: Some(default),
            inactive: false,
            menu: Vec::new(),
        }
    }

    fn uvc() -> Vec<ControlInfo> {
        vec![
            control("auto_exposure", sys::CID_EXPOSURE_AUTO, 0, 3, 3),
            control("exposure_time_absolute", sys::CID_EXPOSURE_ABSOLUTE, 3, 2047, 250),
            control("gain", sys::CID_GAIN, 0, 255, 32),
            control("white_balance_automatic", sys::CID_AUTO_WHITE_BALANCE, 0, 1, 1),
            control("white_balance_temperature", sys::CID_WHITE_BALANCE_TEMPERATURE, 2800, 6500, 4600),
            control("power_line_frequency", 0x0098_0918, 0, 2, 1),
        ]
    }

    #[test]
    fn nominal_controls_give_the_camera_its_own_automatics_back() {
        let plan = plan_controls(&CameraControls::default(), &uvc());
        assert_eq!(
            plan,
            vec![
                ("auto_exposure".to_string(), 3),
                ("gain".to_string(), 32),
                ("white_balance_automatic".to_string(), 1)
            ]
        );
    }

    #[test]
    fn exposure_and_gain_scale_the_defaults_within_range() {
        let c = CameraControls { exposure: 2.0, gain: 100.0, white_balance_k: 3200.0, ..Default::default() };
        let plan = plan_controls(&c, &uvc());
        assert_eq!(
            plan,
            vec![
                ("auto_exposure".to_string(), 1),
                ("exposure_time_absolute".to_string(), 500),
                ("gain".to_string(), 255),
                ("white_balance_automatic".to_string(), 0),
                ("white_balance_temperature".to_string(), 3200),
            ]
        );
        // The controller at nominal exposure still holds it manual.
        let held = CameraControls { manual_exposure: true, ..Default::default() };
        assert!(plan_controls(&held, &uvc()).contains(&("exposure_time_absolute".to_string(), 250)));
    }

    #[test]
    fn a_uvc_cameras_control_list_costs_a_frame_a_few_kilobytes() {
        // The twenty controls a common UVC camera (a C920's) lists, as each frame carries them.
        let names = [
            "Brightness",
            "Contrast",
            "Saturation",
            "White Balance, Automatic",
            "Gain",
            "Power Line Frequency",
            "White Balance Temperature",
            "Sharpness",
            "Backlight Compensation",
            "Auto Exposure",
            "Exposure Time, Absolute",
            "Exposure, Dynamic Framerate",
            "Pan, Absolute",
            "Tilt, Absolute",
            "Focus, Absolute",
            "Focus, Automatic Continuous",
            "Zoom, Absolute",
            "Hue",
            "Gamma",
            "LED1 Mode",
        ];
        let source_controls: Vec<ControlInfo> = names
            .iter()
            .enumerate()
            .map(|(i, n)| ControlInfo {
                key: control_key(n),
                name: n.to_string(),
                menu: if i % 5 == 0 {
                    vec![(0, "Disabled".into()), (1, "50 Hz".into()), (2, "60 Hz".into())]
                } else {
                    vec![]
                },
                ..control(n, 0x0098_0900 + i as u32, -64, 10_000, 128)
            })
            .collect();
        // Two set by this server: the list carries what was set, the driver's value otherwise.
        let applied = [("gain".to_string(), 200), ("brightness".to_string(), -3)].into_iter().collect();
        let controls = wire_controls(&source_controls, &applied);
        assert_eq!(controls.len(), names.len());
        for (wire, info) in controls.iter().zip(&source_controls) {
            assert_eq!((&wire.key, &wire.name, wire.min, wire.max), (&info.key, &info.name, info.min, info.max));
            let want = match info.key.as_str() {
                "gain" => 200,
                "brightness" => -3,
                _ => 128,
            };
            assert_eq!(wire.value, want, "{}", info.key);
            assert_eq!(wire.menu_names.len(), info.menu.len(), "{}", info.key);
        }
        assert_eq!(controls.iter().find(|c| c.key == "gain").map(|c| c.value), Some(200));
        let state = omicam_protocol::pb::CameraState { controls, ..Default::default() };
        let bytes = prost::Message::encoded_len(&state);
        assert!((1000..2500).contains(&bytes), "{bytes} bytes a frame for 20 controls");
    }

    #[test]
    fn named_controls_follow_the_mapped_ones() {
        let c = CameraControls { named: vec![("power_line_frequency".into(), 1)], ..Default::default() };
        assert_eq!(plan_controls(&c, &uvc()).last(), Some(&("power_line_frequency".to_string(), 1)));
    }

    #[test]
    fn a_machine_without_cameras_lists_none_and_a_missing_node_is_waited_for() {
        let empty = std::env::temp_dir().join(format!("omicam-no-dev-{}", std::process::id()));
        std::fs::create_dir_all(&empty).unwrap();
        assert!(list_cameras(&empty).is_empty());
        std::fs::remove_dir_all(&empty).ok();
        let spec: V4l2Spec = "/dev/omicam-no-such-video".parse().unwrap();
        match V4l2Source::open(&spec) {
            Err(SourceError::Read { error, .. }) => assert_eq!(error.kind(), std::io::ErrorKind::NotFound),
            Err(e) => panic!("expected NotFound, got {e}"),
            Ok(_) => panic!("a node that does not exist opened"),
        }
        let e = V4l2Source::open(&"/dev/null".parse().unwrap()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("/dev/null") && e.contains("not a V4L2 device"), "{e}");
    }
}
