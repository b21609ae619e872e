//! Writes the seed inputs of the fuzz targets (`fuzz/`): one valid input of each kind per target,
//! made by the project's own writers, so the fuzzers start from what the readers accept.
//!
//! `cargo run -p omicam --example fuzz_seeds -- fuzz/seeds`

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use omicam::calibrate::{CalPoint, points};
use omicam::config::Config;
use omicam::core::{ConfigStore, Core};
use omicam::field::{FieldGrid, FieldModel};
use omicam::frame::RgbImage;
use omicam::record::{RecordOptions, Recorder};
use omicam::source::SourceSpec;
use omicam_protocol::link::ControllerReport;
use omicam_protocol::pb::{self, Envelope, envelope::Body};
use omicam_protocol::write_envelope;
use prost::Message;

const SHIPPED: &str = include_str!("../../assets/omicam.toml");

fn main() -> Result<()> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "fuzz/seeds".into()));
    let picture = picture();
    let jpeg = omicam::jpeg::default_codec().encode(&picture, 80)?;

    let requests = requests();
    let mut all = Vec::new();
    for (name, body) in &requests {
        let bytes = envelopes(std::slice::from_ref(body))?;
        write(&out, "session", name, &bytes)?;
        all.extend(bytes);
    }
    write(&out, "session", "all", &all)?;

    let mask = omicam_protocol::mask::encode_mask(&[255, 0, 0, 255].repeat(12), 8, 6);
    let frame = Body::Frame(pb::Frame {
        frame_number: 7,
        jpeg: jpeg.clone().into(),
        masks: vec![pb::Mask { class_id: 0, zlib: mask.into(), width: 8, height: 6 }],
        ..Default::default()
    });
    let hello = Body::Hello(pb::Hello {
        protocol_version: omicam_protocol::PROTOCOL_VERSION,
        client_name: "seed".into(),
        ..Default::default()
    });
    for chunk in [1u8, 64, 255] {
        let mut bytes = vec![chunk];
        bytes.extend(envelopes(&[hello.clone(), frame.clone()])?);
        write(&out, "envelope_codec", &format!("hello-frame-{chunk}"), &bytes)?;
    }

    write(&out, "config", "file", format!("#file\n{SHIPPED}").as_bytes())?;
    let edits = "vision.mirror_radius_px = 300\nstream.jpeg_quality = 60\n\
                 localisation.enabled = false\nvision.crop = { x = 0, y = 0, width = 96, height = 72 }\n";
    write(&out, "config", "edits", edits.as_bytes())?;
    write(&out, "config", "get", b"vision.classes")?;

    let field = FieldModel::preset("international")?;
    write(&out, "field_file", "international-5cm.ff", &FieldGrid::rasterise(&field, 5).encode())?;
    let toml = omicam::field::preset_toml("international").context("preset")?;
    write(&out, "field_file", "international.toml", toml.as_bytes())?;

    let ini = "[Thresholds]\nminBall = 125,53,51\nmaxBall = 255,125,150\nminYellow = 180,150,0\n\
               maxYellow = 255,255,90\nminBlue = 0,40,110\nmaxBlue = 80,130,255\nminLine = 190,190,190\n\
               maxLine = 255,255,255\n[Vision]\ncropRect = 248,6,791,711\nrobotMaskRadius = 70\n\
               mirrorRadius = 384\nmirrorModel = 2.5 * x + 0.004 * x^2\n";
    write(&out, "ini_import", "2020-style.ini", ini.as_bytes())?;

    let marks: Vec<CalPoint> = (1..=12)
        .map(|i| {
            let r = 40.0 + 25.0 * f64::from(i);
            CalPoint { radius_px: r, distance_cm: 0.02 * r * r / 10.0 + 0.3 * r }
        })
        .collect();
    write(&out, "calibration_csv", "tape-marks.csv", points::to_csv(&marks).as_bytes())?;

    let mut mjpeg = jpeg.clone();
    mjpeg.extend(&jpeg);
    write(&out, "camera_jpeg", "one.jpg", &jpeg)?;
    write(&out, "camera_jpeg", "two.mjpg", &mjpeg)?;

    let report =
        ControllerReport { forward_cm: 2.5, left_cm: -0.5, turn_deg: 1.0, has_imu: true, imu_heading_deg: 91.0 }
            .encode_to_vec();
    let mut line = vec![3u8, 0x00, 0x55]; // a chunk size, then noise before the first frame
    line.extend(omicam::link::frame(&report)?);
    line.extend(omicam::link::frame(&report)?);
    write(&out, "robot_link", "two-reports", &line)?;

    write(&out, "recording", "three-frames.mcap", &recording(&jpeg)?)?;
    println!("seeds written under {}", out.display());
    Ok(())
}

/// A 96x72 picture with the field's colours in bands (small, so seeds stay small).
fn picture() -> RgbImage {
    let (w, h) = (96u32, 72u32);
    let colours = [[20, 110, 40], [230, 230, 230], [250, 120, 20], [230, 200, 30], [30, 60, 200]];
    let data = (0..w * h).flat_map(|i| colours[((i % w) / 7 + (i / w) / 9) as usize % colours.len()]).collect();
    RgbImage::from_raw(w, h, data).unwrap_or_else(|| RgbImage::new(w, h))
}

/// One of every request a client sends, with values a user would.
fn requests() -> Vec<(&'static str, Body)> {
    let edit = |key: &str, value: &str| pb::ConfigEdit { key: key.into(), value_toml: value.into() };
    vec![
        ("get-config", Body::GetConfig(pb::GetConfig { key: "vision.mirror_radius_px".into() })),
        (
            "set-config",
            Body::SetConfig(pb::SetConfig {
                edits: vec![edit("vision.mirror_radius_px", "350"), edit("stream.jpeg_quality", "70")],
            }),
        ),
        ("save-config", Body::SaveConfig(pb::SaveConfig {})),
        ("reload-config", Body::ReloadConfig(pb::ReloadConfig {})),
        ("revert-config", Body::RevertConfig(pb::RevertConfig {})),
        ("save-profile", Body::SaveProfile(pb::SaveProfile { name: "venue".into() })),
        ("load-profile", Body::LoadProfile(pb::LoadProfile { name: "venue".into() })),
        ("list-profiles", Body::ListProfiles(pb::ListProfiles {})),
        ("diff-profiles", Body::DiffProfiles(pb::DiffProfiles { a: "venue".into(), b: "running".into() })),
        (
            "apply-sections",
            Body::ApplySections(pb::ApplySections {
                toml: "[stream]\njpeg_quality = 50\n".into(),
                origin: "seed".into(),
            }),
        ),
        ("pause", Body::SetPaused(pb::SetPaused { paused: true })),
        (
            "get-pixels",
            Body::GetPixels(pb::GetPixels {
                rect: Some(pb::Rect { x: 10, y: 10, width: 20, height: 20 }),
                max_pixels: 400,
                frame_number: 0,
            }),
        ),
        (
            "set-pose",
            Body::SetPose(pb::SetPose { pose: Some(pb::Pose { x_cm: 20.0, y_cm: -30.0, heading_deg: 90.0 }) }),
        ),
        ("relocalise", Body::Relocalise(pb::Relocalise {})),
        (
            "odometry",
            Body::Odometry(pb::Odometry {
                forward_cm: 3.0,
                left_cm: 0.5,
                turn_deg: 2.0,
                has_imu: true,
                imu_heading_deg: 45.0,
            }),
        ),
        (
            "start-recording",
            Body::StartRecording(pb::StartRecording {
                images_hz: 5.0,
                evidence_hz: 1.0,
                label: "seed".into(),
                frames_hz: 0.0,
            }),
        ),
        ("stop-recording", Body::StopRecording(pb::StopRecording {})),
        ("replay-control", Body::ReplayControl(pb::ReplayControl { op: Some(pb::replay_control::Op::Step(1)) })),
        ("capture-frame", Body::CaptureFrame(pb::CaptureFrame { set: "seed".into() })),
        ("check-frame-set", Body::CheckFrameSet(pb::CheckFrameSet { set: "seed".into() })),
        (
            "get-costmap",
            Body::GetCostmap(pb::GetCostmap {
                frame_number: 0,
                window_cm: 40.0,
                step_cm: 4.0,
                heading_deg: None,
                centre: None,
            }),
        ),
        ("get-field", Body::GetField(pb::GetField {})),
        (
            "stream-settings",
            Body::SetStreamSettings(pb::SetStreamSettings { settings: Some(pb::StreamSettings::default()) }),
        ),
        ("ping", Body::Ping(pb::Ping { client_time_us: 1 })),
    ]
}

/// The bodies as length-prefixed envelopes, as a client writes them.
fn envelopes(bodies: &[Body]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    for (i, body) in bodies.iter().enumerate() {
        write_envelope(&mut out, &Envelope { request_id: i as u64 + 1, body: Some(body.clone()) })?;
    }
    Ok(out)
}

/// A recording of three frames of `jpeg` through the real frame loop and recorder.
fn recording(jpeg: &[u8]) -> Result<Vec<u8>> {
    let dir = std::env::temp_dir().join(format!("omicron-fuzz-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let still = dir.join("still.jpg");
    std::fs::write(&still, jpeg)?;
    let source = omicam::source::open(&format!("image:{}", still.display()).parse::<SourceSpec>()?, Some(30.0))?;
    let path = dir.join("seed.mcap");
    let recorder = Recorder::start(&path, RecordOptions::default())?;
    let mut cfg = Config::default();
    cfg.localisation.enabled = false;
    let core = Core::start_recording(Arc::new(ConfigStore::new(cfg)), source, Some(recorder))?;
    let frames = core.handle().frames;
    let deadline = Instant::now() + Duration::from_secs(30);
    while frames.borrow().as_ref().is_none_or(|f| f.frame_number < 3) {
        anyhow::ensure!(Instant::now() < deadline, "three frames were not processed within 30 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(core);
    let bytes = std::fs::read(&path)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(bytes)
}

fn write(out: &Path, target: &str, name: &str, bytes: &[u8]) -> Result<()> {
    let dir = out.join(target);
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join(name), bytes).with_context(|| format!("cannot write seed {target}/{name}"))
}
