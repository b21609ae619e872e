//! The automatic exposure on the `lights` scene: the light drops to 30 % and flickers; with the
//! controller the floor's luma is back on target within 15 frames of each change and the ball
//! and goals are found, without it they are lost in much of the dim part.

use omicam::exposure::ExposureConfig;
use omicam::world::{Scene, bench_exposure};

#[test]
fn the_controller_holds_the_floor_through_a_dimming_and_a_flicker() {
    let scene = Scene::load("lights").expect("scene");
    // The drop (settles at frame 90) and the flicker (settles at 186), not the recovery.
    let b = bench_exposure(&scene, 220, ExposureConfig::default()).expect("bench");
    assert_eq!(b.changes.len(), 2, "{:?}", b.changes);
    for c in &b.changes {
        let frames = c.frames_to_converge.unwrap_or_else(|| panic!("never converged after frame {}", c.frame));
        assert!(frames <= 15, "{frames} frames after the change at frame {}", c.frame);
    }
    assert!(b.off.changes.iter().all(|c| c.frames_to_converge.is_none()), "without it the floor stays dark");
    assert!(b.detected_share_on >= 0.95, "{}", b.detected_share_on);
    assert!(b.detected_share_off < 0.9, "the dim light defeats the thresholds without it: {}", b.detected_share_off);
    assert!(b.mean_y_error < 0.1 * b.target_y, "{} against {}", b.mean_y_error, b.target_y);
}
