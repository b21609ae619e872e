//! What the fuzz targets share: running an accepted config's vision once, so "accepted" always
//! means "the frame loop survives it", and a heap that stops the run on an oversized allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::RefCell;
use std::io::Write;
use std::sync::{Arc, OnceLock};

use omicam::config::Config;
use omicam::frame::RgbImage;
use omicam_core::pipeline::{FrameInput, Pipeline};

/// A small frame with the field's colours in bands, made once; any crop is clamped to it.
fn frame() -> &'static RgbImage {
    static FRAME: OnceLock<RgbImage> = OnceLock::new();
    FRAME.get_or_init(|| {
        let (w, h) = (96u32, 72u32);
        let colours = [[20, 110, 40], [230, 230, 230], [250, 120, 20], [230, 200, 30], [30, 60, 200]];
        let data = (0..w * h).flat_map(|i| colours[((i % w) / 7 + (i / w) / 9) as usize % colours.len()]).collect();
        RgbImage::from_raw(w, h, data).unwrap_or_else(|| RgbImage::new(w, h))
    })
}

/// Checks what the server checks before putting `cfg` in force; when it passes, puts it in
/// force in a pipeline and runs one frame, as the frame loop does after an edit. A panic here
/// is a value validation let through.
pub fn accept_and_run(cfg: &Config) {
    thread_local! {
        static PIPELINE: RefCell<Option<Pipeline>> = const { RefCell::new(None) };
    }
    if !cfg.validate().is_empty() {
        return;
    }
    // Vision only: building the localiser's maps per execution would be the whole run; the
    // session target runs the full frame loop.
    let mut cfg = cfg.clone();
    cfg.localisation.enabled = false;
    PIPELINE.with_borrow_mut(|slot| {
        let pipeline = match slot {
            Some(p) => {
                p.set_config(Arc::new(cfg), 2).expect("a config that validates compiles");
                p
            }
            None => slot.insert(Pipeline::vision_only(&cfg).expect("a config that validates compiles")),
        };
        let _ = pipeline.step(&FrameInput::new(frame().clone(), 1, 0));
    });
}

/// A scratch path of this process's own, `omicron-fuzz-KIND-PID` in `/dev/shm` (memory) where
/// there is one; those of fuzzing processes that are gone are removed first.
pub fn scratch(kind: &str) -> std::path::PathBuf {
    let shm = std::path::Path::new("/dev/shm");
    let root = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
    let prefix = format!("omicron-fuzz-{kind}-");
    for entry in std::fs::read_dir(&root).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name.strip_prefix(&prefix).and_then(|rest| rest.split('.').next()) else { continue };
        if pid.parse::<u32>().is_ok() && !std::path::Path::new("/proc").join(pid).exists() {
            let path = entry.path();
            let _ = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
        }
    }
    root.join(format!("{prefix}{}", std::process::id()))
}

/// The largest one allocation a target may ask for: 1 GiB, `fuzz/run.sh`'s `-malloc_limit_mb`.
pub const MAX_ONE_ALLOCATION: usize = 1 << 30;

/// The system heap, except that a request over [`MAX_ONE_ALLOCATION`] aborts the run, so the
/// input is saved as a crash. libFuzzer's own `-malloc_limit_mb` works only under a sanitizer,
/// and these targets run without one: a reader that reserved gigabytes it never touched would
/// otherwise pass, since the resident-memory limit sees only pages written.
pub struct LimitedHeap;

/// Says which request was refused and aborts, formatting the size by hand: the formatting
/// machinery may allocate, and this runs inside the allocator.
fn refuse(size: usize) -> ! {
    let mut digits = [0u8; 20];
    let mut at = digits.len();
    let mut rest = size;
    loop {
        at -= 1;
        digits[at] = b'0' + (rest % 10) as u8;
        rest /= 10;
        if rest == 0 {
            break;
        }
    }
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(b"omicron-fuzz: one allocation of ");
    let _ = err.write_all(&digits[at..]);
    let _ = err.write_all(b" bytes, over the 1 GiB limit\n");
    std::process::abort()
}

// SAFETY: every call goes to `System` with the arguments it came with; only a request over the
// limit is stopped, before it reaches the system heap.
unsafe impl GlobalAlloc for LimitedHeap {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ONE_ALLOCATION {
            refuse(layout.size());
        }
        // SAFETY: the caller upholds `alloc`'s contract, passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ONE_ALLOCATION {
            refuse(layout.size());
        }
        // SAFETY: as `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this heap, which is `System`'s.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > MAX_ONE_ALLOCATION {
            refuse(new_size);
        }
        // SAFETY: as `dealloc`, and the caller upholds `realloc`'s contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static HEAP: LimitedHeap = LimitedHeap;
