//! Mirror calibration on the 2020 team's own clicked points (`calibration/model.csv`), checked
//! against an independent solver and the figures in `omicam-2020-facts.md`. Needs
//! `../shared/data/omicron-2020`; without it these tests say so on stderr and, under CI, fail.

use std::path::PathBuf;

use omicam::calibrate::{self, CalPoint, ModelKind, points};
use omicam::vision::DewarpModel;

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/omicron-2020");
    if p.is_dir() {
        return Some(p);
    }
    let msg = format!("shared data not found at {}: calibration tests on the 2020 data did not run", p.display());
    crate::support::not_run(&msg);
    None
}

fn model_csv() -> Option<Vec<CalPoint>> {
    let data = shared()?;
    Some(points::load(&data.join("calibration/model.csv")).expect("model.csv reads"))
}

/// Reference degree-`d` least squares: normal equations in `t = (r - m) / s` solved by Gaussian
/// elimination with partial pivoting, then expanded to raw powers by the binomial theorem.
/// Shares no code with the library's QR fit.
fn reference_poly(pts: &[CalPoint], d: usize) -> Vec<f64> {
    let n = d + 1;
    let m = pts.iter().map(|p| p.radius_px).sum::<f64>() / pts.len() as f64;
    let s = pts.iter().map(|p| (p.radius_px - m).abs()).fold(0.0, f64::max);
    // Augmented normal equations [T^T T | T^T y], one row per unknown.
    let mut g = vec![vec![0.0; n + 1]; n];
    for p in pts {
        let t = (p.radius_px - m) / s;
        for (i, row) in g.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().take(n).enumerate() {
                *v += t.powi(i as i32) * t.powi(j as i32);
            }
            row[n] += t.powi(i as i32) * p.distance_cm;
        }
    }
    for k in 0..n {
        let piv = (k..n).max_by(|&a, &b| g[a][k].abs().total_cmp(&g[b][k].abs())).expect("k < n");
        g.swap(k, piv);
        let pivot_row = g[k].clone();
        for row in g.iter_mut().skip(k + 1) {
            let f = row[k] / pivot_row[k];
            for (v, pv) in row.iter_mut().zip(&pivot_row).skip(k) {
                *v -= f * pv;
            }
        }
    }
    let mut beta = vec![0.0; n];
    for k in (0..n).rev() {
        beta[k] = (g[k][n] - (k + 1..n).map(|j| g[k][j] * beta[j]).sum::<f64>()) / g[k][k];
    }
    // sum_k beta_k s^-k (r - m)^k, with (r - m)^k = sum_j C(k, j) r^j (-m)^(k - j).
    let mut raw = vec![0.0; n];
    for (k, b) in beta.iter().enumerate() {
        let mut binom = 1.0;
        for (j, r) in raw.iter_mut().enumerate().take(k + 1) {
            *r += b / s.powi(k as i32) * binom * (-m).powi((k - j) as i32);
            binom = binom * (k - j) as f64 / (j + 1) as f64;
        }
    }
    raw
}

#[test]
fn poly5_on_the_2020_points_matches_an_independent_solver_and_the_2020_figures() {
    let Some(pts) = model_csv() else { return };
    assert_eq!(pts.len(), 12);
    let r = calibrate::report(ModelKind::Poly(5), &pts, 384.0).expect("poly5 fits");
    eprintln!("poly5 on model.csv: {r:?}");
    assert!(r.r2 >= 0.999, "R² {}", r.r2);
    // The facts file's own figures for this fit: R² 0.99919, RMSE 0.49 cm.
    assert!((r.r2 - 0.99919).abs() < 1e-5, "R² {}", r.r2);
    assert!((r.rmse - 0.49).abs() < 0.005, "RMSE {}", r.rmse);
    let ours = r.coefficients();
    let reference = reference_poly(&pts, 5);
    eprintln!("poly5 coefficients: ours {ours:?}\n                    reference {reference:?}");
    // Tolerance: the normal equations square the condition number of the scaled Vandermonde
    // matrix (about 30 for degree 5 on 12 points in [-1, 1], so about 1e3 squared: 13 of 16
    // digits survive); expanding to raw powers multiplies rounding by at most
    // (1 + |m| / s)^5 = (1 + 190 / 81)^5, about 400. 1e-12 * 1e3 * 400 is well under 1e-7.
    for (k, (a, b)) in ours.iter().zip(&reference).enumerate() {
        let rel = (a - b).abs() / b.abs();
        assert!(rel < 1e-7, "c{k}: ours {a:e}, reference {b:e}, relative difference {rel:e}");
    }
    // And both predict the points alike to the micrometre.
    let refm = DewarpModel::Polynomial { coefficients: reference };
    for p in &pts {
        assert!((r.dewarp.distance_cm(p.radius_px) - refm.distance_cm(p.radius_px)).abs() < 1e-6);
    }
}

#[test]
fn exp_on_the_2020_points_matches_the_2020_figures_and_every_model_is_reported() {
    let Some(pts) = model_csv() else { return };
    let r = calibrate::report(ModelKind::Exp, &pts, 384.0).expect("exp fits");
    let DewarpModel::Exp { a, b } = r.dewarp else { panic!("{:?}", r.dewarp) };
    // The facts file: a = 1.7038, b = 0.013226, R² 0.9952.
    assert!((a - 1.7038).abs() < 5e-4 && (b - 0.013226).abs() < 5e-7, "a {a} b {b}");
    assert!((r.r2 - 0.9952).abs() < 1e-4, "R² {}", r.r2);
    let all = calibrate::report_all(&pts, 384.0);
    eprintln!(
        "{:<11} {:>9} {:>8} {:>8} {:>8} {:>9} {:>9}",
        "model", "R²", "RMSE", "max", "LOO", "monotonic", "edge cm"
    );
    for (k, rep) in &all {
        match rep {
            Ok(r) => eprintln!(
                "{:<11} {:>9.6} {:>8.4} {:>8.4} {:>8} {:>9} {:>9.1}",
                r.model,
                r.r2,
                r.rmse,
                r.max_residual,
                r.loo_rmse.map_or("-".into(), |v| format!("{v:.4}")),
                r.monotonic,
                r.edge_cm
            ),
            Err(e) => eprintln!("{k:<11} {e}"),
        }
    }
    for (k, rep) in &all {
        let r = rep.as_ref().unwrap_or_else(|e| panic!("{k}: {e}"));
        // A straight line is the worst fit (R² 0.936); everything else explains the curve.
        let least = if *k == ModelKind::Poly(1) { 0.93 } else { 0.97 };
        assert!(r.r2 > least, "{k}: {r:?}");
        // Higher degrees can only fit the same points better (nested least squares).
        if let ModelKind::Poly(d) = k
            && *d > 1
        {
            let lower = all.iter().find(|(kk, _)| *kk == ModelKind::Poly(d - 1)).unwrap().1.as_ref().unwrap();
            assert!(r.rmse <= lower.rmse + 1e-9, "poly{d} {} > poly{} {}", r.rmse, d - 1, lower.rmse);
        }
    }
    let spline = all.iter().find(|(k, _)| *k == ModelKind::Spline).unwrap().1.as_ref().unwrap();
    assert!(spline.rmse < 1e-9, "the spline passes through the points");
    let auto = calibrate::choose_auto(&all).expect("some model is monotonic");
    eprintln!("{}", auto.reason);
    assert!(auto.chosen.monotonic);
    let best_loo = all
        .iter()
        .filter_map(|(_, r)| r.as_ref().ok())
        .filter(|r| r.monotonic)
        .filter_map(|r| r.loo_rmse)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(auto.chosen.loo_rmse, Some(best_loo));
}

/// Renders the built-in `tape` scene, finds its strips along the tape, pairs them with 5, 10,
/// ... cm, fits, and compares the fit with the scene's true mirror profile.
#[test]
fn tape_scene_round_trip_recovers_the_true_mirror_within_a_centimetre() {
    use omicam::calibrate::marks::{self, MarkConfig, Polarity};
    use omicam::world::{Renderer, Scene, Scratch};
    let scene = Scene::load("tape").expect("tape scene");
    let tape = scene.spec.tape.clone().expect("the tape scene has tape");
    let cam = scene.spec.camera.clone();
    let state = scene.state(0);
    let (img, truth) = Renderer::new(&scene, 2).render(state, &mut Scratch::default());
    let true_model = truth.camera.profile.clone();
    // The "click": the far end of the tape, half a spacing beyond the last strip. The profile
    // stops there: further out the outer line (76 cm away) is another white strip on green, which
    // the detector finds too when let run to the mirror edge.
    let (s, c) = tape.direction_deg.to_radians().sin_cos();
    let end_cm = tape.first_cm + tape.spacing_cm * (f64::from(tape.count) - 0.5);
    let far = [tape.origin[0] + c * end_cm, tape.origin[1] + s * end_cm];
    let rel = state.pose.robot_from_field(far);
    let towards = cam.project([rel[0], rel[1], 0.0]).expect("the tape's end is in view");
    let cfg = MarkConfig {
        start_px: cam.body_radius_px + 2.0,
        end_px: (towards[0] - cam.centre_px[0]).hypot(towards[1] - cam.centre_px[1]),
        polarity: Polarity::Bright,
        ..MarkConfig::default()
    };
    let found = marks::find_marks(&img, cam.centre_px, towards, &cfg);
    let distances = tape.distances_cm();
    eprintln!("tape: {} strips laid, {} found", distances.len(), found.len());
    assert_eq!(found.len(), distances.len(), "{found:?}");
    let mut worst_px: f64 = 0.0;
    for (m, d) in found.iter().zip(&distances) {
        let r_true = true_model.radius_px(*d, cam.radius_px).expect("in range");
        eprintln!("  {d:>4} cm: found {:.2} px, true {r_true:.2} px, contrast {:.0}", m.radius_px, m.contrast);
        worst_px = worst_px.max((m.radius_px - r_true).abs());
    }
    let pts = marks::to_points(&found, tape.first_cm, tape.spacing_cm);
    let (lo, hi) = (pts[0].radius_px, pts[pts.len() - 1].radius_px);
    for kind in [ModelKind::Poly(5), ModelKind::ExpOffset, ModelKind::Spline] {
        let r = calibrate::report(kind, &pts, cam.radius_px).expect("fits");
        let err = (0..=400)
            .map(|i| lo + (hi - lo) * f64::from(i) / 400.0)
            .map(|px| (r.dewarp.distance_cm(px) - true_model.distance_cm(px)).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "  {kind}: RMSE {:.3} cm, max error against the true mirror over {lo:.0}-{hi:.0} px: {err:.3} cm",
            r.rmse
        );
        assert!(err < 1.0, "{kind}: {err} cm");
    }
    eprintln!("  worst mark radius error {worst_px:.2} px");
    assert!(worst_px < 1.0, "every strip within a pixel of where the true mirror puts it");
}

/// The 2020 team's real tape frame: dark marks on a white strip, to the robot's left in the image.
#[test]
fn frame7_tape_marks_are_found_on_the_real_image() {
    use omicam::calibrate::marks::{self, MarkConfig, Polarity};
    let Some(data) = shared() else { return };
    let img = omicam::source::decode_image_file(&data.join("calibration/frame7_tape.jpg")).expect("decodes");
    assert_eq!((img.width, img.height), (791, 711));
    // The 2020 config's mirror centre: the crop centre (395, 355); mirror radius 384 px.
    let text = std::fs::read_to_string(data.join("config/omicam.ini")).expect("omicam.ini");
    let cfg2020 = omicam::ini::import_ini(&text).expect("imports");
    let centre: [f64; 2] = [395.0, 355.0];
    eprintln!(
        "2020 config: mirror radius {} px, robot mask {} px",
        cfg2020.vision.mirror_radius_px, cfg2020.vision.robot_mask_radius_px
    );
    // The far end of the tape as seen in the image (looked at by eye: the white strip ends at
    // about (115, 393), 283 px out); the profile runs from the robot's bumper to there.
    let towards: [f64; 2] = [115.0, 393.0];
    let cfg = MarkConfig {
        start_px: 90.0,
        end_px: (towards[0] - centre[0]).hypot(towards[1] - centre[1]),
        half_width_px: 2.0,
        window_px: 21.0,
        min_contrast: 8.0,
        max_width_px: 14.0,
        min_separation_px: 3.0,
        polarity: Polarity::Dark,
        ..MarkConfig::default()
    };
    let found = marks::find_marks(&img, centre, towards, &cfg);
    let radii: Vec<String> = found.iter().map(|m| format!("{:.1} ({:.0})", m.radius_px, m.contrast)).collect();
    eprintln!("frame7_tape: {} marks at px (contrast): {}", found.len(), radii.join(", "));
    let clicked = points::load(&data.join("calibration/model.csv")).expect("model.csv");
    let list: Vec<String> = clicked.iter().map(|c| format!("{:.1}", c.radius_px)).collect();
    eprintln!("model.csv (clicked by the 2020 team): {}", list.join(", "));
    // A person sees 12 strips (the 2020 team clicked 12); the outer four are 2-3 px wide and
    // 5-10 levels darker than the tape after JPEG, below this threshold. The eight found are
    // the clear ones.
    assert!((8..=12).contains(&found.len()), "{radii:?}");
    // Where the strips are distinct (180-240 px), each found mark is one the 2020 team clicked,
    // to within the 2.5 px their clicks scatter by.
    for m in found.iter().filter(|m| (180.0..240.0).contains(&m.radius_px)) {
        let nearest = clicked.iter().map(|c| (c.radius_px - m.radius_px).abs()).fold(f64::INFINITY, f64::min);
        assert!(nearest < 2.5, "mark at {:.1} px is {nearest:.1} px from every click", m.radius_px);
    }
}

/// A scene like `centre-still` whose mirror differs from the default config's: a different
/// profile and the centre 3 px right, 2 px up of where the config says.
fn miscalibrated_scene() -> omicam::world::Scene {
    use omicam::world::Scene;
    let mut spec = Scene::load("centre-still").expect("scene").spec;
    spec.camera.profile = DewarpModel::ExpOffset { a: 2.4, b: 0.0125, c: -2.0 };
    spec.camera.centre_px = [spec.camera.centre_px[0] + 3.0, spec.camera.centre_px[1] - 2.0];
    Scene::from_spec(spec, "miscalibrated").expect("valid scene")
}

#[test]
fn field_lines_at_a_known_pose_recover_the_mirror_and_its_centre() {
    use omicam::calibrate::auto::{self, AutoConfig};
    use omicam::config::Config;
    use omicam::field::DistanceMap;
    use omicam::vision::Vision;
    use omicam::world::{Renderer, Scratch};
    let scene = miscalibrated_scene();
    let state = scene.state(0);
    let (img, truth) = Renderer::new(&scene, 2).render(state, &mut Scratch::default());
    let cfg = Config::default();
    let out = Vision::new(&(&cfg.vision).into()).expect("vision").process(&img);
    let line = cfg.vision.classes.iter().position(|c| c.name == "line").expect("line class");
    let mask = &out.masks[line];
    let acfg = AutoConfig {
        start_px: cfg.vision.robot_mask_radius_px + 2.0,
        end_px: cfg.vision.mirror_radius_px - 10.0,
        ..AutoConfig::default()
    };
    let nominal = cfg.vision.mirror_centre_px;
    let runs = auto::observe_runs(mask, nominal, &acfg);
    let map = DistanceMap::build(&scene.field, 1.0, 100.0);
    let start = std::time::Instant::now();
    let r = auto::calibrate_lines(&runs, nominal, &cfg.vision.dewarp, state.pose, &map, &acfg).expect("fits");
    let secs = start.elapsed().as_secs_f64();
    let true_model = &truth.camera.profile;
    let true_centre =
        [truth.camera.centre_px[0] - f64::from(out.crop.x), truth.camera.centre_px[1] - f64::from(out.crop.y)];
    let [lo, hi] = r.radius_range_px;
    let max_err = |m: &DewarpModel| {
        (0..=200)
            .map(|i| lo + (hi - lo) * f64::from(i) / 200.0)
            .map(|px| (m.distance_cm(px) - true_model.distance_cm(px)).abs())
            .fold(0.0, f64::max)
    };
    let before = max_err(&cfg.vision.dewarp);
    let after = max_err(&r.model);
    let centre_err = (r.centre_px[0] - true_centre[0]).hypot(r.centre_px[1] - true_centre[1]);
    eprintln!(
        "line calibration: {} runs, {} inliers, RMS {:.3} cm, median {:.3} cm, {} grid evaluations, {} LM iterations, {secs:.2} s",
        r.points, r.inliers, r.rms_cm, r.median_cm, r.grid_evaluations, r.iterations
    );
    eprintln!(
        "  over {lo:.0}-{hi:.0} px: starting model off by up to {before:.2} cm, fitted by {after:.3} cm; centre {:?} (true {true_centre:?}), {centre_err:.2} px off",
        r.centre_px
    );
    assert!(before > 5.0, "the starting config is really wrong ({before} cm)");
    assert!(after < 1.0, "recovered within 1 cm over the radii where lines are seen: {after} cm");
    assert!(centre_err < 1.0, "centre within a pixel: {centre_err} px");
}
