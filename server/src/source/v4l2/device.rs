//! One V4L2 device node: what it can do (formats, sizes, rates, controls), setting its format,
//! rate and controls, and memory-mapped streaming that always hands back the newest frame.
//!
//! The one module of the server with `unsafe`: the kernel interface is ioctls on raw structs and
//! mapped memory. Each block says why it holds.
#![allow(unsafe_code)]

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::Duration;

use super::sys::{self, c_text, fourcc_text};

/// An open device node.
pub struct Device {
    fd: OwnedFd,
    path: PathBuf,
}

/// What `VIDIOC_QUERYCAP` says.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Identity {
    /// The kernel driver (`uvcvideo`).
    pub driver: String,
    /// The device's name.
    pub card: String,
    /// Where it is attached (`usb-0000:00:14.0-1`).
    pub bus: String,
    /// It captures video (a UVC camera's metadata node does not).
    pub capture: bool,
    /// It streams through buffers (what this source needs).
    pub streaming: bool,
}

/// One pixel format with the sizes and rates the device offers in it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FormatInfo {
    /// Four-character code (`MJPG`, `YUYV`).
    pub fourcc: String,
    /// The driver's description.
    pub description: String,
    /// Sizes, largest first.
    pub sizes: Vec<SizeInfo>,
}

/// One frame size and its frame rates.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SizeInfo {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Frame rates, fastest first (empty when the driver lists none).
    pub fps: Vec<f64>,
}

/// One control: its range and value.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ControlInfo {
    /// The name `[camera] controls` uses (`power_line_frequency`).
    pub key: String,
    /// The driver's name (`Power Line Frequency`).
    pub name: String,
    /// The V4L2 control id.
    pub id: u32,
    /// `int`, `bool`, `menu`, `button`, `int64` or `int_menu`.
    pub kind: &'static str,
    /// Lowest value.
    pub min: i64,
    /// Highest value.
    pub max: i64,
    /// Step between values.
    pub step: i64,
    /// The driver's default.
    pub default: i64,
    /// The value now, when it can be read.
    pub value: Option<i64>,
    /// Inactive now (an exposure while automatic exposure is on).
    pub inactive: bool,
    /// For menus: each value and its name.
    pub menu: Vec<(i64, String)>,
}

/// The name a control is set by: the driver's, lower case, words joined by `_`.
pub fn control_key(name: &str) -> String {
    let mut key = String::new();
    for word in name.split(|c: char| !c.is_ascii_alphanumeric()).filter(|w| !w.is_empty()) {
        if !key.is_empty() {
            key.push('_');
        }
        key.push_str(&word.to_ascii_lowercase());
    }
    key
}

impl Device {
    /// Opens a node for capture (non-blocking: frames are waited for with `poll`).
    pub fn open(path: &Path) -> io::Result<Self> {
        use std::os::unix::ffi::OsStrExt;
        let c = std::ffi::CString::new(path.as_os_str().as_bytes())
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "a device path with a NUL byte"))?;
        // SAFETY: `c` is a valid NUL-terminated path; the returned descriptor is owned below.
        let fd = unsafe { libc::open(c.as_ptr(), libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `fd` was just opened and is owned by nothing else.
        Ok(Device { fd: unsafe { OwnedFd::from_raw_fd(fd) }, path: path.to_path_buf() })
    }

    /// The node's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// One ioctl on the node with `arg` as its in/out struct, retried when a signal interrupts it.
    fn ioctl<T>(&self, request: u64, arg: &mut T) -> io::Result<()> {
        loop {
            // SAFETY: every request number in `sys` is paired with the struct of the size encoded
            // in it, so the kernel reads and writes within `arg`.
            let r = unsafe { libc::ioctl(self.fd.as_raw_fd(), request as _, arg as *mut T) };
            if r >= 0 {
                return Ok(());
            }
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(e);
            }
        }
    }

    /// Who the device is and whether it can stream video.
    pub fn identity(&self) -> io::Result<Identity> {
        // SAFETY: plain-old-data struct; all-zero is a valid value.
        let mut cap: sys::Capability = unsafe { std::mem::zeroed() };
        self.ioctl(sys::VIDIOC_QUERYCAP, &mut cap)
            .map_err(|e| io::Error::new(e.kind(), format!("not a V4L2 device (VIDIOC_QUERYCAP: {e})")))?;
        let caps = if cap.capabilities & sys::CAP_DEVICE_CAPS != 0 { cap.device_caps } else { cap.capabilities };
        Ok(Identity {
            driver: c_text(&cap.driver),
            card: c_text(&cap.card),
            bus: c_text(&cap.bus_info),
            capture: caps & sys::CAP_VIDEO_CAPTURE != 0,
            streaming: caps & sys::CAP_STREAMING != 0,
        })
    }

    /// Every capture format with its sizes and rates.
    pub fn formats(&self) -> Vec<FormatInfo> {
        let mut out = Vec::new();
        for index in 0..64 {
            // SAFETY: plain-old-data struct; all-zero is a valid value.
            let mut d: sys::FmtDesc = unsafe { std::mem::zeroed() };
            d.index = index;
            d.kind = sys::BUF_TYPE_VIDEO_CAPTURE;
            if self.ioctl(sys::VIDIOC_ENUM_FMT, &mut d).is_err() {
                break;
            }
            let mut sizes = self.sizes(d.pixelformat);
            sizes.sort_by_key(|s| std::cmp::Reverse(u64::from(s.width) * u64::from(s.height)));
            out.push(FormatInfo { fourcc: fourcc_text(d.pixelformat), description: c_text(&d.description), sizes });
        }
        out
    }

    fn sizes(&self, pixel_format: u32) -> Vec<SizeInfo> {
        let mut out = Vec::new();
        for index in 0..256 {
            let mut s = sys::FrmSizeEnum { index, pixel_format, ..Default::default() };
            if self.ioctl(sys::VIDIOC_ENUM_FRAMESIZES, &mut s).is_err() {
                break;
            }
            // A stepwise or continuous range is given by its largest size, the one asked for most.
            let (width, height) =
                if s.kind == sys::FRMSIZE_TYPE_DISCRETE { (s.sizes[0], s.sizes[1]) } else { (s.sizes[1], s.sizes[4]) };
            out.push(SizeInfo { width, height, fps: self.rates(pixel_format, width, height) });
            if s.kind != sys::FRMSIZE_TYPE_DISCRETE {
                break;
            }
        }
        out
    }

    fn rates(&self, pixel_format: u32, width: u32, height: u32) -> Vec<f64> {
        let mut out = Vec::new();
        for index in 0..64 {
            let mut i = sys::FrmIvalEnum { index, pixel_format, width, height, ..Default::default() };
            if self.ioctl(sys::VIDIOC_ENUM_FRAMEINTERVALS, &mut i).is_err() {
                break;
            }
            // A range is given by its fastest rate (the minimum interval).
            if let Some(fps) = fps_of(i.intervals[0]) {
                out.push(fps);
            }
            if i.kind != sys::FRMIVAL_TYPE_DISCRETE {
                break;
            }
        }
        out.sort_by(|a, b| b.total_cmp(a));
        out
    }

    /// Every control the driver lists, with its range and value.
    pub fn controls(&self) -> Vec<ControlInfo> {
        let mut out = Vec::new();
        let mut id = sys::CTRL_FLAG_NEXT_CTRL;
        for _ in 0..1024 {
            // SAFETY: plain-old-data struct; all-zero is a valid value.
            let mut q: sys::QueryCtrl = unsafe { std::mem::zeroed() };
            q.id = id;
            if self.ioctl(sys::VIDIOC_QUERYCTRL, &mut q).is_err() {
                break;
            }
            id = q.id | sys::CTRL_FLAG_NEXT_CTRL;
            if q.flags & sys::CTRL_FLAG_DISABLED != 0 || q.kind == sys::CTRL_TYPE_CTRL_CLASS {
                continue;
            }
            let kind = match q.kind {
                sys::CTRL_TYPE_INTEGER => "int",
                sys::CTRL_TYPE_BOOLEAN => "bool",
                sys::CTRL_TYPE_MENU => "menu",
                sys::CTRL_TYPE_BUTTON => "button",
                sys::CTRL_TYPE_INTEGER64 => "int64",
                sys::CTRL_TYPE_INTEGER_MENU => "int_menu",
                _ => continue, // strings, arrays: nothing a camera tab sets
            };
            let name = c_text(&q.name);
            let menu = if matches!(q.kind, sys::CTRL_TYPE_MENU | sys::CTRL_TYPE_INTEGER_MENU) {
                self.menu(q.id, q.kind, q.minimum, q.maximum)
            } else {
                Vec::new()
            };
            out.push(ControlInfo {
                key: control_key(&name),
                name,
                id: q.id,
                kind,
                min: q.minimum.into(),
                max: q.maximum.into(),
                step: q.step.into(),
                default: q.default_value.into(),
                value: self.control(q.id).ok().map(i64::from),
                inactive: q.flags & sys::CTRL_FLAG_INACTIVE != 0,
                menu,
            });
        }
        out
    }

    fn menu(&self, id: u32, kind: u32, min: i32, max: i32) -> Vec<(i64, String)> {
        let mut out = Vec::new();
        for index in min.max(0)..=max.clamp(0, 255) {
            let mut m = sys::QueryMenu { id, index: index as u32, name: [0; 32], reserved: 0 };
            if self.ioctl(sys::VIDIOC_QUERYMENU, &mut m).is_err() {
                continue; // menus may have holes
            }
            let name = m.name;
            let label = if kind == sys::CTRL_TYPE_INTEGER_MENU {
                let mut v = [0u8; 8];
                v.copy_from_slice(&name[..8]);
                i64::from_le_bytes(v).to_string()
            } else {
                c_text(&name)
            };
            out.push((i64::from(index), label));
        }
        out
    }

    /// A control's value.
    pub fn control(&self, id: u32) -> io::Result<i32> {
        let mut c = sys::Control { id, value: 0 };
        self.ioctl(sys::VIDIOC_G_CTRL, &mut c)?;
        Ok(c.value)
    }

    /// Sets a control.
    pub fn set_control(&self, id: u32, value: i32) -> io::Result<()> {
        let mut c = sys::Control { id, value };
        self.ioctl(sys::VIDIOC_S_CTRL, &mut c)
    }

    /// Asks for a size and pixel format; the format the driver chose (it may differ).
    pub fn set_format(&self, width: u32, height: u32, pixelformat: u32) -> io::Result<sys::PixFormat> {
        // SAFETY: plain-old-data struct; all-zero is a valid value.
        let mut f: sys::Format = unsafe { std::mem::zeroed() };
        f.kind = sys::BUF_TYPE_VIDEO_CAPTURE;
        f.fmt.pix = sys::PixFormat { width, height, pixelformat, field: sys::FIELD_NONE, ..Default::default() };
        self.ioctl(sys::VIDIOC_S_FMT, &mut f)?;
        // SAFETY: for a capture buffer type the kernel fills the `pix` member.
        Ok(unsafe { f.fmt.pix })
    }

    /// Asks for a frame rate; the rate the driver chose, when it says.
    pub fn set_fps(&self, fps: f64) -> io::Result<Option<f64>> {
        // SAFETY: plain-old-data struct; all-zero is a valid value.
        let mut p: sys::StreamParm = unsafe { std::mem::zeroed() };
        p.kind = sys::BUF_TYPE_VIDEO_CAPTURE;
        self.ioctl(sys::VIDIOC_G_PARM, &mut p)?;
        if p.capture.capability & sys::CAP_TIMEPERFRAME == 0 {
            return Ok(None);
        }
        p.capture.timeperframe = sys::Fract { numerator: 1000, denominator: (fps * 1000.0).round() as u32 };
        self.ioctl(sys::VIDIOC_S_PARM, &mut p)?;
        Ok(fps_of(p.capture.timeperframe))
    }
}

/// Frames per second of a frame interval.
fn fps_of(interval: sys::Fract) -> Option<f64> {
    (interval.numerator > 0 && interval.denominator > 0)
        .then(|| f64::from(interval.denominator) / f64::from(interval.numerator))
}

/// One mapped buffer.
struct Mapped {
    ptr: *mut libc::c_void,
    len: usize,
}

/// A frame as the device delivered it.
pub struct Captured {
    /// The bytes (a JPEG for MJPEG, packed pixels for YUYV).
    pub bytes: Vec<u8>,
    /// When the driver stamped it, microseconds of `CLOCK_MONOTONIC`, when it did.
    pub monotonic_us: Option<i64>,
    /// The driver's frame counter.
    pub sequence: u32,
    /// Frames that were ready but older, dropped for this one.
    pub skipped: u32,
}

/// A device streaming into memory-mapped buffers.
pub struct Stream {
    device: Device,
    buffers: Vec<Mapped>,
}

// SAFETY: the mappings are only touched through `&mut self`; the pointers are owned by the stream.
unsafe impl Send for Stream {}

impl Stream {
    /// Maps `count` buffers, queues them all and starts streaming.
    pub fn start(device: Device, count: u32) -> io::Result<Self> {
        let mut req = sys::RequestBuffers {
            count,
            kind: sys::BUF_TYPE_VIDEO_CAPTURE,
            memory: sys::MEMORY_MMAP,
            ..Default::default()
        };
        device.ioctl(sys::VIDIOC_REQBUFS, &mut req)?;
        if req.count == 0 {
            return Err(io::Error::other("the driver gave no buffers"));
        }
        let mut stream = Stream { device, buffers: Vec::new() };
        for index in 0..req.count {
            let mut b = buffer(index);
            stream.device.ioctl(sys::VIDIOC_QUERYBUF, &mut b)?;
            let len = b.length as usize;
            // SAFETY: offset and length are the driver's for this buffer; the mapping is
            // unmapped in Drop.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    len,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    stream.device.fd.as_raw_fd(),
                    b.m.offset as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(io::Error::last_os_error());
            }
            stream.buffers.push(Mapped { ptr, len });
            stream.device.ioctl(sys::VIDIOC_QBUF, &mut b)?;
        }
        let mut kind = sys::BUF_TYPE_VIDEO_CAPTURE as i32;
        stream.device.ioctl(sys::VIDIOC_STREAMON, &mut kind)?;
        Ok(stream)
    }

    /// The device, for its controls.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Waits up to `timeout` for a frame and returns the newest one ready: older ready frames
    /// go back to the driver unread, so the pipeline never works on a stale picture. `None`
    /// when no frame came in time.
    pub fn newest(&mut self, timeout: Duration) -> io::Result<Option<Captured>> {
        let mut pfd = libc::pollfd { fd: self.device.fd.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut pfd, 1, ms) };
        if r < 0 {
            let e = io::Error::last_os_error();
            return if e.kind() == io::ErrorKind::Interrupted { Ok(None) } else { Err(e) };
        }
        if r == 0 {
            return Ok(None);
        }
        if pfd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 && pfd.revents & libc::POLLIN == 0 {
            return Err(io::Error::new(io::ErrorKind::BrokenPipe, "the device stopped streaming (it went away?)"));
        }
        let mut newest: Option<sys::Buffer> = None;
        let mut skipped = 0;
        loop {
            let mut b = buffer(0);
            match self.device.ioctl(sys::VIDIOC_DQBUF, &mut b) {
                Ok(()) => {}
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e),
            }
            if b.flags & sys::BUF_FLAG_ERROR != 0 || b.bytesused == 0 {
                self.device.ioctl(sys::VIDIOC_QBUF, &mut b)?;
                continue;
            }
            if let Some(mut older) = newest.replace(b) {
                skipped += 1;
                self.device.ioctl(sys::VIDIOC_QBUF, &mut older)?;
            }
        }
        let Some(mut b) = newest else { return Ok(None) };
        let mapped = self
            .buffers
            .get(b.index as usize)
            .ok_or_else(|| io::Error::other("the driver named a buffer it did not give"))?;
        let used = (b.bytesused as usize).min(mapped.len);
        // SAFETY: the buffer is dequeued (the driver does not write it) and `used` is within
        // the mapping.
        let bytes = unsafe { std::slice::from_raw_parts(mapped.ptr as *const u8, used) }.to_vec();
        let monotonic_us = (b.flags & sys::BUF_FLAG_TIMESTAMP_MASK == sys::BUF_FLAG_TIMESTAMP_MONOTONIC)
            .then(|| b.timestamp.sec * 1_000_000 + b.timestamp.usec);
        let sequence = b.sequence;
        self.device.ioctl(sys::VIDIOC_QBUF, &mut b)?;
        Ok(Some(Captured { bytes, monotonic_us, sequence, skipped }))
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        let mut kind = sys::BUF_TYPE_VIDEO_CAPTURE as i32;
        let _ = self.device.ioctl(sys::VIDIOC_STREAMOFF, &mut kind);
        for m in &self.buffers {
            // SAFETY: each mapping was made by `start` with this length and is unmapped once.
            unsafe { libc::munmap(m.ptr, m.len) };
        }
    }
}

fn buffer(index: u32) -> sys::Buffer {
    // SAFETY: plain-old-data struct; all-zero is a valid value.
    let mut b: sys::Buffer = unsafe { std::mem::zeroed() };
    b.index = index;
    b.kind = sys::BUF_TYPE_VIDEO_CAPTURE;
    b.memory = sys::MEMORY_MMAP;
    b
}

/// `CLOCK_MONOTONIC` now, microseconds (the clock V4L2 stamps buffers with).
pub fn monotonic_now_us() -> i64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid timespec to write.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec * 1_000_000 + ts.tv_nsec / 1000
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_keys_are_snake_case_names() {
        assert_eq!(control_key("Power Line Frequency"), "power_line_frequency");
        assert_eq!(control_key("White Balance Temperature, Auto"), "white_balance_temperature_auto");
        assert_eq!(control_key("Exposure (Absolute)"), "exposure_absolute");
    }

    #[test]
    fn a_file_that_is_not_a_device_is_named_as_such() {
        let dev = Device::open(Path::new("/dev/null")).expect("/dev/null opens");
        let e = dev.identity().unwrap_err().to_string();
        assert!(e.contains("not a V4L2 device"), "{e}");
        assert_eq!(
            Device::open(Path::new("/dev/omicam-no-such-video")).err().map(|e| e.kind()),
            Some(io::ErrorKind::NotFound)
        );
    }

    #[test]
    fn frame_intervals_become_rates() {
        assert_eq!(fps_of(sys::Fract { numerator: 1, denominator: 60 }), Some(60.0));
        assert_eq!(
            fps_of(sys::Fract { numerator: 1001, denominator: 30000 }).map(|f| (f * 100.0).round()),
            Some(2997.0)
        );
        assert_eq!(fps_of(sys::Fract { numerator: 0, denominator: 30 }), None);
    }
}
