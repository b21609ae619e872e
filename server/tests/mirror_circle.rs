//! The mirror circle found on rendered frames, against the renderer's true mirror.

use omicam::calibrate::circle::fit_mirror_circle;
use omicam::world::{Renderer, Scene, Scratch};

#[test]
fn the_mirror_circle_of_a_rendered_frame_is_found_within_a_third_of_a_pixel() {
    for name in ["centre-still", "tape"] {
        let scene = Scene::load(name).expect("built-in scene");
        let cam = scene.spec.camera.clone();
        let (img, _) = Renderer::new(&scene, 2).render(scene.state(0), &mut Scratch::default());
        // A first guess 12 px off, as a user's rough click or an old config would be.
        let guess = [cam.centre_px[0] + 9.0, cam.centre_px[1] - 8.0];
        let fit = fit_mirror_circle(&img, guess, cam.radius_px * 1.15, 180).expect("a circle");
        let err = (fit.centre[0] - cam.centre_px[0]).hypot(fit.centre[1] - cam.centre_px[1]);
        eprintln!(
            "{name}: centre {err:.3} px off, radius {:+.3} px, RMS {:.3} px over {} edges",
            fit.radius - cam.radius_px,
            fit.rms_px,
            fit.edges
        );
        assert!(err < 0.3, "{name}: centre {:?} vs true {:?} ({err:.2} px)", fit.centre, cam.centre_px);
        assert!((fit.radius - cam.radius_px).abs() < 1.0, "{name}: radius {} vs {}", fit.radius, cam.radius_px);
        assert!(fit.edges > 40, "{name}: {} edges", fit.edges);
    }
}
