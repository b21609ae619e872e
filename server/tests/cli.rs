//! The `omicam` binary end to end: `serve` on an ephemeral port, `watch` against it.

use std::process::{Command, Stdio};
use std::time::Duration;

use crate::support::{BIN, output_within, serve, temp_dir};

#[test]
fn watch_reports_full_resolution_frames_as_json() {
    let server = serve(&["--source", "synthetic", "--fps", "30"]);
    let out = Command::new(BIN).args(["watch", &server.1, "--frames", "30", "--json"]).output().unwrap();
    assert!(out.status.success(), "watch failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object on stdout");
    assert_eq!(v["frames"], 30);
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(791), Some(711)));
    for key in ["fps", "bytes_per_s", "latency_ms_median"] {
        assert!(v[key].as_f64().is_some_and(|x| x > 0.0), "{key} = {}", v[key]);
    }
}

#[test]
fn serve_streams_an_image_file_source() {
    let dir = std::env::temp_dir().join(format!("omicam-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("still.png");
    let mut img = image::RgbImage::new(1280, 720);
    for (x, _, p) in img.enumerate_pixels_mut() {
        *p = image::Rgb([(x % 256) as u8, 120, 40]);
    }
    img.save(&path).unwrap();
    let spec = format!("image:{}", path.display());
    let server = serve(&["--source", &spec, "--fps", "20"]);
    let out = Command::new(BIN).args(["watch", &server.1, "--frames", "5"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("791x711"), "{text}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn serve_starts_without_a_source_that_is_not_there_and_streams_it_once_it_is() {
    let dir = std::env::temp_dir().join(format!("omicam-cli-late-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("late.png");
    let spec = format!("image:{}", path.display());
    let server = serve(&["--source", &spec, "--fps", "20"]);
    // Serving already: a client connects and waits, and the picture appears.
    let watch = Command::new(BIN)
        .args(["watch", &server.1, "--frames", "3", "--timeout", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    image::RgbImage::from_pixel(1280, 720, image::Rgb([40, 120, 40])).save(dir.join("late.tmp.png")).unwrap();
    std::fs::rename(dir.join("late.tmp.png"), &path).unwrap();
    let out = watch.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("791x711"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_bad_config_is_refused_naming_file_and_key() {
    let dir = std::env::temp_dir().join(format!("omicam-badcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("robot.toml");
    let text = omicam::config::DEFAULT_CONFIG_TOML.replace("jpeg_quality = 60", "jpeg_quality = 600");
    std::fs::write(&path, text).unwrap();
    let out = Command::new(BIN).args(["serve", "--config"]).arg(&path).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robot.toml") && err.contains("jpeg_quality"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn watch_against_a_closed_port_fails_clearly() {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    // It gives up by itself (waited for up to 60 s, far past its 2 s timeout), naming the port.
    let out = output_within(
        Command::new(BIN).args(["watch", &format!("127.0.0.1:{port}"), "--timeout", "2"]),
        Duration::from_secs(60),
    )
    .expect("watch gives up on a closed port instead of waiting for ever");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot connect") && err.contains(&port.to_string()), "{err}");
}

#[test]
fn an_unknown_source_is_refused_with_the_forms_it_accepts() {
    let out = Command::new(BIN).args(["serve", "--source", "webcam0", "--listen", "127.0.0.1:0"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("webcam0") && err.contains("mjpeg:PATH"), "{err}");
}

#[test]
fn cameras_lists_the_machines_v4l2_devices_and_none_is_not_an_error() {
    let out = Command::new(BIN).args(["cameras", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let list: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).expect("a JSON array");
    let nodes = std::fs::read_dir("/dev")
        .map(|d| d.flatten().filter(|e| e.file_name().to_string_lossy().starts_with("video")).count())
        .unwrap_or(0);
    assert_eq!(list.len(), nodes, "one entry per /dev/video node: {list:?}");
    for cam in &list {
        assert!(cam["path"].as_str().is_some_and(|p| p.starts_with("/dev/video")), "{cam}");
        assert!(cam["identity"].is_object() || cam["error"].is_string(), "{cam}");
    }
    if nodes == 0 {
        let text = Command::new(BIN).arg("cameras").output().unwrap();
        assert!(text.status.success());
        assert!(String::from_utf8_lossy(&text.stdout).contains("no V4L2 devices"));
    }
}

#[test]
fn a_camera_that_is_not_plugged_in_is_waited_for_and_a_wrong_one_is_named() {
    // Not there yet: the server serves, and keeps trying it every second: when something
    // appears at the path, the next try opens it and says what is wrong with it.
    let dir = temp_dir("cli-late-camera");
    let device = dir.join("video9");
    let spec = format!("v4l2:{}?width=640&height=480&fps=30", device.display());
    let server = serve(&["--source", &spec]);
    assert!(std::net::TcpStream::connect(&server.1).is_ok(), "serving without its camera");
    std::fs::write(&device, b"not a camera").expect("written");
    let said = server.wait_for_log("not a V4L2 device", Duration::from_secs(30));
    assert!(said.as_ref().is_ok_and(|line| line.contains("video9")), "the retry did not open the new file: {said:?}");
    drop(server);
    std::fs::remove_dir_all(dir).ok();
    // There but not a camera, or asked for nonsense: refused, saying what is wrong.
    for (spec, says) in [
        ("v4l2:/dev/null", "not a V4L2 device"),
        ("v4l2:/dev/video0?fps=fast", "fps=fast"),
        ("v4l2:/dev/video0?format=h264", "expected mjpeg or yuyv"),
    ] {
        let out = Command::new(BIN).args(["serve", "--source", spec, "--listen", "127.0.0.1:0"]).output().unwrap();
        assert!(!out.status.success(), "{spec} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{spec}: {err}");
    }
}

#[test]
fn render_writes_a_frame_and_its_ground_truth() {
    let dir = temp_dir("cli-render");
    let (png, truth) = (dir.join("f.png"), dir.join("t.json"));
    let out = Command::new(BIN)
        .args(["render", "--scene", "match-like", "--frame", "120", "--out"])
        .arg(&png)
        .arg("--truth")
        .arg(&truth)
        .output()
        .expect("omicam render runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&png).expect("a PNG").to_rgb8();
    assert_eq!(img.dimensions(), (1280, 720));
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&truth).expect("truth")).expect("JSON");
    assert_eq!(t["frame"], 120);
    for key in ["x_cm", "y_cm", "heading_deg"] {
        assert!(t["pose"][key].is_f64(), "pose.{key}");
    }
    let ball = t["objects"].as_array().expect("objects").iter().find(|o| o["class"] == "ball").expect("ball");
    for key in ["field_xy_cm", "centroid_px", "distance_cm", "bearing_deg", "visible_fraction"] {
        assert!(!ball[key].is_null(), "ball.{key}");
    }
    // The truth's centroid is where the image shows orange.
    let c = &ball["centroid_px"];
    let (x, y) = (c[0].as_f64().expect("x").round() as u32, c[1].as_f64().expect("y").round() as u32);
    let p = img.get_pixel(x, y);
    assert!(p[0] > 150 && p[1] < 140 && p[2] < 90, "pixel at the ball centroid is {p:?}");
    assert!(t["line_points"].as_array().expect("line points").len() > 20);
    assert_eq!(t["camera"]["profile"]["kind"], "exp");

    // --pose places the robot; a pose off the board is refused clearly.
    let out = Command::new(BIN)
        .args(["render", "--scene", "centre-still", "--pose", "30,-20,90", "--out"])
        .arg(&png)
        .arg("--truth")
        .arg(&truth)
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&truth).expect("truth")).expect("JSON");
    assert_eq!((t["pose"]["x_cm"].as_f64(), t["pose"]["heading_deg"].as_f64()), (Some(30.0), Some(90.0)));
    let out = Command::new(BIN)
        .args(["render", "--scene", "centre-still", "--pose", "500,0,0", "--out"])
        .arg(&png)
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("off the"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = Command::new(BIN).args(["render", "--scene", "wembley", "--out"]).arg(&png).output().expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("wembley") && err.contains("match-like"), "{err}");
    std::fs::remove_dir_all(dir).expect("cleanup");
}

#[test]
fn field_exports_a_ff_file_that_reads_back() {
    let dir = temp_dir("cli-field");
    let ff = dir.join("intl.ff");
    let out = Command::new(BIN).args(["field", "international", "--ff-out"]).arg(&ff).output().expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = Command::new(BIN).args(["field", "--json"]).arg(&ff).output().expect("runs");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        (v["length"].as_u64(), v["width"].as_u64(), v["line_cells"].as_u64()),
        (Some(243), Some(182), Some(2476))
    );
    let out =
        Command::new(BIN).args(["field", "international", "--json", "--compare"]).arg(&ff).output().expect("runs");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["comparison"]["agree"], 44226);
    std::fs::remove_dir_all(dir).expect("cleanup");
}

#[test]
fn serve_plays_a_named_scene() {
    for scene in ["lap", "centre-still"] {
        let server = serve(&["--source", &format!("synthetic:{scene}")]);
        let out = Command::new(BIN).args(["watch", &server.1, "--frames", "3", "--json"]).output().expect("watch runs");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        assert_eq!(v["frames"], 3);
        let source = v["source"].as_str().expect("the watch summary names the source");
        assert!(source.starts_with(&format!("synthetic scene `{scene}`")), "{scene}: {source}");
    }
}

#[test]
fn localise_finds_a_rendered_pose_with_no_estimate() {
    let dir = temp_dir("cli-localise");
    let png = dir.join("f.png");
    let out = Command::new(BIN)
        .args(["render", "--scene", "centre-still", "--pose", "-35,20,75", "--out"])
        .arg(&png)
        .output()
        .expect("render runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = Command::new(BIN)
        .arg("localise")
        .arg(&png)
        .args(["--scene", "centre-still", "--json"])
        .output()
        .expect("localise runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let (x, y, h) =
        (v["x_cm"].as_f64().expect("x"), v["y_cm"].as_f64().expect("y"), v["heading_deg"].as_f64().expect("h"));
    assert!((x + 35.0).hypot(y - 20.0) < 3.0 && (h - 75.0).abs() < 2.0, "{v}");
    assert_eq!(v["status"], "tracking");
    assert_eq!(v["method"], "search");
    std::fs::remove_dir_all(dir).expect("cleanup");
}

#[test]
fn config_sets_saves_and_refuses_without_the_token() {
    let dir = temp_dir("cli-config-cli");
    let path = dir.join("omicam.toml");
    std::fs::write(&path, omicam::config::DEFAULT_CONFIG_TOML).expect("write config");
    let path_s = path.display().to_string();
    let server = serve(&["--source", "synthetic:centre-still", "--config", &path_s, "--token", "sekrit"]);
    let run = |args: &[&str]| Command::new(BIN).arg("config").arg(&server.1).args(args).output().expect("config runs");
    let out = run(&["set", "stream.max_fps=20", "localisation.filter=average", "--token", "sekrit"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("in force from frame"));
    let out = run(&["get", "stream.max_fps"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "20");
    let out = run(&["save", "--token", "sekrit"]);
    assert!(out.status.success());
    assert!(std::fs::read_to_string(&path).expect("saved").contains("max_fps = 20"));
    let out = run(&["set", "stream.max_fps=5"]);
    assert!(!out.status.success(), "no token, no change");
    assert!(String::from_utf8_lossy(&out.stderr).contains("token"));
    let out = run(&["set", "stream.jpeg_quality=0", "--token", "sekrit"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("stream.jpeg_quality"));
    // Venue profiles: save the running calibration, change it, compare, load it back.
    assert!(run(&["profile", "save", "home", "--token", "sekrit"]).status.success());
    assert!(dir.join("profiles/home.toml").exists());
    assert!(run(&["set", "stream.max_fps=12", "--token", "sekrit"]).status.success());
    let out = run(&["profile", "diff", "home", "running"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "stream.max_fps: 20 -> 12");
    let out = run(&["profile", "list", "--json"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), r#"{"profiles":["home"]}"#);
    assert!(run(&["profile", "load", "home", "--token", "sekrit"]).status.success());
    assert_eq!(String::from_utf8_lossy(&run(&["get", "stream.max_fps"]).stdout).trim(), "20");
    assert!(!run(&["profile", "load", "home"]).status.success(), "loading needs the token");
    // A profile file from this machine (B saved from a review) goes in force as an unsaved edit;
    // a file with other sections is refused by section name and changes nothing.
    let b = dir.join("b.toml");
    let home = std::fs::read_to_string(dir.join("profiles/home.toml")).expect("home profile");
    std::fs::write(&b, home.replace("max_fps = 20", "max_fps = 7")).expect("write b");
    assert!(run(&["profile", "apply", &b.display().to_string(), "--token", "sekrit"]).status.success());
    assert_eq!(String::from_utf8_lossy(&run(&["get", "stream.max_fps"]).stdout).trim(), "7");
    std::fs::write(&b, "[server]\nmax_clients = 200\n").expect("write b");
    let out = run(&["profile", "apply", &b.display().to_string(), "--token", "sekrit"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("calibration sections"), "{out:?}");
    assert_eq!(String::from_utf8_lossy(&run(&["get", "stream.max_fps"]).stdout).trim(), "7");
    let out = run(&["profile", "apply", &dir.join("missing.toml").display().to_string(), "--token", "sekrit"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.toml"), "names the file");
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A calibration CSV of an exact `2 exp(0.012 r)` mirror, 5 cm marks from 5 to 60 cm.
fn write_exp_points(dir: &std::path::Path) -> std::path::PathBuf {
    let mut csv = String::from("Pixel dist,Real dist\r\n");
    for k in 1..=12 {
        let d = 5.0 * f64::from(k);
        csv.push_str(&format!("{},{d}\r\n", (d / 2.0).ln() / 0.012));
    }
    let path = dir.join("points.csv");
    std::fs::write(&path, csv).expect("write points");
    path
}

#[test]
fn fit_dewarp_prints_the_fit_as_json_and_refuses_bad_files() {
    let dir = temp_dir("cli-fit-dewarp");
    let path = write_exp_points(&dir);
    let out = Command::new(BIN).args(["fit-dewarp", "--model", "exp", "--json"]).arg(&path).output().expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with(r#"{"model":"exp","coefficients":["#), "contract's fields first: {text}");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let c = v["coefficients"].as_array().expect("coefficients");
    assert!((c[0].as_f64().unwrap() - 2.0).abs() < 1e-6 && (c[1].as_f64().unwrap() - 0.012).abs() < 1e-9, "{v}");
    assert!(v["r2"].as_f64().unwrap() > 1.0 - 1e-12 && v["rmse"].as_f64().unwrap() < 1e-6, "{v}");
    assert!(v["max_residual"].as_f64().unwrap() < 1e-6 && v["loo_rmse"].as_f64().unwrap() < 1e-6, "{v}");
    // The default mirror radius is the built-in config's.
    assert_eq!(v["mirror_radius_px"], 384.0);
    // Human output: the extrapolation warning with the edge value and the config line.
    let out = Command::new(BIN)
        .args(["fit-dewarp", "--model", "poly3", "--mirror-radius", "300"])
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("beyond 283 px the model extrapolates; at the mirror edge (r=300 px)"), "{text}");
    assert!(text.contains("dewarp = { kind = \"polynomial\", coefficients = ["), "{text}");
    // --all lists every model; auto says why it chose.
    let out = Command::new(BIN).args(["fit-dewarp", "--all"]).arg(&path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for m in ["poly1", "poly7", "exp_offset", "tan", "spline"] {
        assert!(text.lines().any(|l| l.starts_with(m)), "{m} missing: {text}");
    }
    assert!(text.contains("auto: "), "{text}");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "Pixel dist,Real dist\n100,5\n120,ten\n").unwrap();
    let out = Command::new(BIN).arg("fit-dewarp").arg(&bad).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.csv:3: column `Real dist`: expected a number, found `ten`"), "{err}");
    let out = Command::new(BIN).args(["fit-dewarp", "--model", "poly7"]).arg(&bad).output().unwrap();
    assert!(!out.status.success());
    std::fs::remove_dir_all(dir).expect("cleanup");
}

#[test]
fn fit_dewarp_applies_the_model_to_a_running_server_and_saves_it() {
    let dir = temp_dir("cli-fit-dewarp-apply");
    let points = write_exp_points(&dir);
    let config = dir.join("omicam.toml");
    std::fs::write(&config, omicam::config::DEFAULT_CONFIG_TOML).expect("write config");
    let config_s = config.display().to_string();
    let server = serve(&["--source", "synthetic:centre-still", "--config", &config_s, "--token", "sekrit"]);
    let fit = |extra: &[&str]| {
        Command::new(BIN)
            .args(["fit-dewarp", "--model", "exp_offset", "--json", "--apply", &server.1])
            .args(extra)
            .arg(&points)
            .output()
            .expect("fit-dewarp runs")
    };
    let out = fit(&[]);
    assert!(!out.status.success(), "no token, no change");
    assert!(String::from_utf8_lossy(&out.stderr).contains("token"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = fit(&["--token", "sekrit", "--save"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert!(v["applied"]["effective_frame"].as_u64().unwrap() > 0, "{v}");
    #[derive(serde::Deserialize)]
    struct Doc {
        dewarp: omicam::vision::DewarpModel,
    }
    // The printed config line, read as TOML (serde_json's float parsing may be an ulp off).
    let sent = toml::from_str::<Doc>(v["config"].as_str().expect("config line")).expect("config line parses").dewarp;
    let got = Command::new(BIN).args(["config", &server.1, "get", "vision.dewarp"]).output().unwrap();
    let text = String::from_utf8_lossy(&got.stdout);
    let doc: Doc = toml::from_str(&format!("dewarp = {}", text.trim())).unwrap_or_else(|e| panic!("{text}: {e}"));
    assert_eq!(doc.dewarp, sent);
    assert!(matches!(sent, omicam::vision::DewarpModel::ExpOffset { .. }));
    let saved = omicam::config::Config::load(&config).expect("saved config loads");
    assert_eq!(saved.vision.dewarp, sent, "--save wrote it to the robot's file");
    std::fs::remove_dir_all(dir).expect("cleanup");
}

#[test]
fn calibrate_lines_recovers_a_miscalibrated_mirror_from_a_rendered_scene() {
    let dir = temp_dir("cli-calibrate-lines");
    // centre-still with a mirror the default config does not describe: other profile, centre
    // moved 3 px right and 2 px up.
    let scene = omicam::world::Scene::load("centre-still").expect("scene");
    let mut spec = scene.spec.clone();
    spec.name = "miscalibrated".into();
    spec.camera.profile = omicam::vision::DewarpModel::ExpOffset { a: 2.4, b: 0.0125, c: -2.0 };
    spec.camera.centre_px = [646.0, 359.0];
    let path = dir.join("miscalibrated.toml");
    std::fs::write(&path, toml::to_string(&spec).expect("scene as toml")).expect("write scene");
    let source = format!("synthetic:{}", path.display());
    let out = Command::new(BIN)
        .args(["calibrate-lines", "--source", &source, "--pose", "20,-15,30", "--json"])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert!(v["true_model_max_error_cm"].as_f64().unwrap() < 1.0, "{v}");
    assert!(v["true_centre_error_px"].as_f64().unwrap() < 1.0, "{v}");
    let off = v["centre_offset_px"].as_array().unwrap();
    assert!((off[0].as_f64().unwrap() - 3.0).abs() < 1.0 && (off[1].as_f64().unwrap() + 2.0).abs() < 1.0, "{v}");
    let out =
        Command::new(BIN).args(["calibrate-lines", "--source", "webcam", "--pose", "0,0,0"]).output().expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("synthetic:SCENE or image:PATH"));
    std::fs::remove_dir_all(dir).expect("cleanup");
}

/// `omicam bench --end-to-end --json` reports the whole frame: every stage from the JPEG decode
/// to the message, with the figures consistent with each other (a tool check, not a speed test).
#[test]
fn bench_end_to_end_reports_every_stage_of_the_frame() {
    let out = Command::new(BIN)
        .args(["bench", "--source", "synthetic:centre-still", "--end-to-end", "--frames", "5", "--json"])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!((v["frames"].as_u64(), v["threads"].as_u64()), (Some(5), Some(1)));
    let stages = v["stages_ms_median"].as_object().expect("stages");
    for s in ["decode", "crop", "classify", "blobs", "localise", "message"] {
        assert!(stages.get(s).and_then(|x| x.as_f64()).is_some_and(|ms| ms >= 0.0), "{s} in {v}");
    }
    let (median, p95, fps) = (v["total_ms_median"].as_f64(), v["total_ms_p95"].as_f64(), v["fps"].as_f64());
    let (median, p95, fps) = (median.expect("median"), p95.expect("p95"), fps.expect("fps"));
    assert!(median > 0.0 && p95 >= median && fps > 0.0, "{v}");
    assert!(v["stream_encode_ms_median"].as_f64().is_some_and(|ms| ms > 0.0), "{v}");
    // Two threads run the same frame; a count out of range is refused by name.
    let out = Command::new(BIN)
        .args([
            "bench",
            "--source",
            "synthetic:centre-still",
            "--end-to-end",
            "--frames",
            "5",
            "--threads",
            "2",
            "--json",
        ])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["threads"].as_u64(), Some(2), "{v}");
    let out = Command::new(BIN)
        .args(["bench", "--source", "synthetic", "--end-to-end", "--threads", "0"])
        .output()
        .expect("runs");
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--threads 0: expected 1 to 16"));
}

#[test]
fn the_token_is_kept_in_its_file_and_never_logged() {
    use std::io::{BufRead, BufReader};
    let dir = temp_dir("cli-token-log");
    let config = dir.join("omicam.toml");
    std::fs::write(&config, omicam::config::DEFAULT_CONFIG_TOML).expect("write config");
    let mut child = Command::new(BIN)
        .args(["serve", "--listen", "127.0.0.1:0", "--source", "synthetic:centre-still", "--config"])
        .arg(&config)
        .env_remove("OMICAM_TOKEN")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("omicam starts");
    let mut log = Vec::new();
    for line in BufReader::new(child.stderr.take().expect("piped")).lines().map_while(Result::ok) {
        let listening = line.contains("listening on ");
        log.push(line);
        if listening {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    let token = std::fs::read_to_string(omicam::token::path_for(&config)).expect("the token file was made");
    let token = token.trim();
    assert!(token.len() >= 16, "{token}");
    assert!(log.iter().any(|l| l.contains("omicam.token")), "the log says where it is: {log:?}");
    assert!(log.iter().all(|l| !l.contains(token)), "the token is in the log: {log:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pose_from_landmarks_finds_the_pose_a_render_was_made_at_and_refuses_too_few_pairs() {
    let dir = temp_dir("landmarks");
    let scene = omicam::world::Scene::load("centre-still").expect("scene");
    let cam = &scene.spec.camera;
    let mut cfg = omicam::config::Config::default();
    cam.apply_to(&mut cfg.vision);
    let config = dir.join("robot.toml");
    std::fs::write(&config, toml::to_string(&cfg).expect("config serialises")).unwrap();
    let image = dir.join("frame.png");
    image::RgbImage::new(cam.frame_size[0], cam.frame_size[1]).save(&image).unwrap();
    let truth = omicam::coords::Pose { x_cm: 31.0, y_cm: -4.0, heading_deg: 93.0 };
    // Field features a user would click: where the penalty area meets the goal line, its
    // front line, a point of the side line.
    let pairs: Vec<String> = [[96.5, 35.0], [96.5, -35.0], [71.5, 20.0], [0.0, 66.0]]
        .iter()
        .map(|&f| {
            let [fw, l] = truth.robot_from_field(f);
            let px = cam.project([fw, l, 0.0]).expect("in view");
            format!("{:.2},{:.2}={},{}", px[0], px[1], f[0], f[1])
        })
        .collect();
    let run = |pairs: &[String]| {
        let mut cmd = Command::new(BIN);
        cmd.args(["pose-from-landmarks", image.to_str().unwrap(), "--config", config.to_str().unwrap(), "--json"]);
        for p in pairs {
            cmd.args(["--pair", p]);
        }
        cmd.output().unwrap()
    };
    let out = run(&pairs);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let (x, y, h) = (v["x_cm"].as_f64().unwrap(), v["y_cm"].as_f64().unwrap(), v["heading_deg"].as_f64().unwrap());
    assert!((x - truth.x_cm).hypot(y - truth.y_cm) < 0.5, "{v}");
    assert!(omicam::coords::heading_diff_deg(h, truth.heading_deg).abs() < 0.3, "{v}");
    assert!(v["rms_cm"].as_f64().unwrap() < 0.3 && (v["model_scale"].as_f64().unwrap() - 1.0).abs() < 0.01, "{v}");
    assert_eq!(v["pairs"].as_array().map(Vec::len), Some(4));
    let out = run(&pairs[..2]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("at least 3 landmark pairs"), "{err}");
    let out = run(&["1,2=3".to_string(), pairs[0].clone(), pairs[1].clone()]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--pair `1,2=3`"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bench_localise_surveys_the_whole_field_and_refuses_a_bad_grid() {
    let out = Command::new(BIN)
        .args(["bench-localise", "--scene", "centre-still", "--grid", "60", "--headings", "2", "--method", "search"])
        .arg("--json")
        .output()
        .expect("bench-localise runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!((v["grid_cm"].as_f64(), v["headings"].as_u64()), (Some(60.0), Some(2)));
    let m = &v["methods"]["search"];
    assert_eq!(m["poses"], 18, "{m}");
    for key in ["1", "2", "5", "10", "25"] {
        assert!(m["share_within_cm"][key].as_f64().is_some_and(|s| (0.0..=1.0).contains(&s)), "{key}: {m}");
    }
    assert_eq!(m["histogram_10cm"].as_array().map(|h| h.iter().filter_map(|n| n.as_u64()).sum::<u64>()), Some(18));
    for key in ["median_cm", "max_cm", "search_ms_median", "search_ms_max"] {
        assert!(m[key].is_f64(), "{key}: {m}");
    }
    let out =
        Command::new(BIN).args(["bench-localise", "--scene", "centre-still", "--grid", "1"]).output().expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--grid 1: expected a step of 5 to 200 cm"));
}
