//! The marker tracker: the region of interest is taken when it holds the marker, the whole
//! frame when it does not, and the region changes nothing in the result.

use hvs_control::camera::Intrinsics;
use hvs_control::vision::{
    DetectorConfig, MarkerModel, MarkerTracker, NotFound, Region, Search, TrackerConfig, detect,
};
use image::GrayImage;
use nalgebra::Vector2;

use crate::vision_broad::{add_noise, broad_case, load_noisy};
use crate::vision_regressions::{look_at, render, worst_centre_error};

fn tracker() -> MarkerTracker {
    MarkerTracker::new(MarkerModel::default(), DetectorConfig::default())
}

/// A tracker that skips the direct refinement of the expected corners.
fn region_tracker() -> MarkerTracker {
    let config = TrackerConfig {
        refine_expected_corners: false,
        ..TrackerConfig::default()
    };
    MarkerTracker::with_config(MarkerModel::default(), DetectorConfig::default(), config)
}

fn tracked(search: Option<Search>) -> bool {
    matches!(search, Some(Search::Prediction | Search::Region(_)))
}

fn largest_difference(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}

/// The same frame twice: the second is found from the expected corners (or, with that
/// skipped, in the region around the first detection), and either gives the full-frame result
/// (refinement runs on the whole image to the same fixed point, to its tolerance).
#[test]
fn tracked_searches_give_the_full_frame_result() {
    for name in [
        "b0000_pos",
        "b0007_pos",
        "b0084_pos",
        "b0162_pos",
        "b0069_pos",
        "b0117_pos",
    ] {
        let img = load_noisy(&broad_case(name));
        let full = detect(&img, &MarkerModel::default(), &DetectorConfig::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        for (mut t, path) in [(tracker(), "prediction"), (region_tracker(), "region")] {
            let first = t.track(&img).unwrap();
            assert_eq!(t.last_search(), Some(Search::FullFrame), "{name}");
            assert_eq!(first, full, "{name}");
            let second = t
                .track(&img)
                .unwrap_or_else(|e| panic!("{name}: {path}: {e}"));
            match (path, t.last_search()) {
                ("prediction", Some(Search::Prediction)) => {}
                ("region", Some(Search::Region(region))) => {
                    let frame = f64::from(img.width()) * f64::from(img.height());
                    assert!(
                        region.area() as f64 <= 0.6 * frame,
                        "{name}: region {region:?}"
                    );
                }
                (_, other) => panic!("{name}: {path}: searched {other:?}"),
            }
            let d = largest_difference(&second.points, &full.points);
            let dc = largest_difference(
                &second.all_corners().copied().collect::<Vec<_>>(),
                &full.all_corners().copied().collect::<Vec<_>>(),
            );
            assert!(
                d < 0.01 && dc < 0.02,
                "{name}: {path}: {d:.4} px (centres), {dc:.4} px (corners) from the full frame's"
            );
        }
    }
}

/// A marker moving about 15 px and turning a little per frame, 640x480, with a jump of 40 px
/// more at frame 6: after the first frame every frame is tracked, from the expected corners
/// when the motion is steady, in the region otherwise, with the full frame's result.
#[test]
fn a_moving_marker_is_tracked() {
    let k = Intrinsics::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap();
    let mut t = tracker();
    for frame in 0..10 {
        let f = f64::from(frame);
        let (r, tr) = look_at(1.2, -20.0 + 3.0 * f, 10.0, -8.0 + 1.5 * f);
        // Shift the marker across the image (camera translation along its x).
        let jump = if frame >= 6 { 0.1 } else { 0.0 };
        let (mut img, truth) = render(
            &k,
            (
                r,
                tr + nalgebra::Vector3::new(-0.25 + 0.03 * f + jump, 0.02 * f, 0.0),
            ),
            0.7,
            1.0,
        );
        add_noise(&mut img, 2.0, 100 + frame as u64);
        let found = t
            .track(&img)
            .unwrap_or_else(|e| panic!("frame {frame}: {e}"));
        let full = detect(&img, &MarkerModel::default(), &DetectorConfig::default()).unwrap();
        let err = worst_centre_error(&found, &truth);
        let d = largest_difference(&found.points, &full.points);
        assert!(
            err < 0.2 && d < 0.01,
            "frame {frame}: centre error {err:.3} px, {d:.4} px from the full frame's"
        );
        // Frames 1-2 and 6-8: the velocity (or its change) is not known or large; 3-5 and 9:
        // constant velocity.
        match (frame, t.last_search()) {
            (0, Some(Search::FullFrame)) | (1 | 2 | 6..=8, Some(Search::Region(_))) => {}
            (3..=5 | 9, Some(Search::Prediction)) => {}
            (_, other) => panic!("frame {frame}: searched {other:?}"),
        }
    }
}

/// A frame without the marker: the region fails, the whole frame is searched and the reason
/// is the whole frame's; the next frame with the marker is searched around the last place,
/// with a wider margin.
#[test]
fn a_lost_marker_falls_back_to_the_whole_frame() {
    let img = load_noisy(&broad_case("b0000_pos"));
    let blank = GrayImage::from_fn(img.width(), img.height(), |x, _| {
        image::Luma([if x < 640 { 90 } else { 200 }])
    });
    let mut t = tracker();
    t.track(&img).unwrap();
    let (before, _) = t.next_region(img.width(), img.height()).unwrap();
    let e = t.track(&blank).unwrap_err();
    assert!(
        matches!(t.last_search(), Some(Search::FullFrameAfterRegion(_))),
        "{:?}",
        t.last_search()
    );
    assert_eq!(
        e,
        detect(&blank, &MarkerModel::default(), &DetectorConfig::default()).unwrap_err()
    );
    let (after, _) = t.next_region(img.width(), img.height()).unwrap();
    assert!(after.area() > before.area(), "{before:?} then {after:?}");
    t.track(&img).unwrap();
    assert!(tracked(t.last_search()), "{:?}", t.last_search());
}

/// A prediction from the servo loop places the region; a wrong one costs a full-frame search,
/// not the detection; a non-finite one is ignored.
#[test]
fn predictions_place_the_search() {
    let case = broad_case("b0000_pos");
    let img = load_noisy(&case);
    let mut t = tracker();
    let found = t.track(&img).unwrap();
    t.set_prediction(&found.points);
    t.track(&img).unwrap();
    assert_eq!(t.last_search(), Some(Search::Prediction));
    let far = found
        .points
        .map(|p| Vector2::new(1280.0 - p.x, 720.0 - p.y));
    t.set_prediction(&far);
    let again = t.track(&img).unwrap();
    assert!(
        matches!(t.last_search(), Some(Search::FullFrameAfterRegion(_))),
        "{:?}",
        t.last_search()
    );
    assert!(largest_difference(&again.points, &found.points) < 0.01);
    t.set_prediction(&[Vector2::new(f64::NAN, 0.0); 4]);
    t.track(&img).unwrap();
    assert_eq!(t.last_search(), Some(Search::Prediction));
    t.reset();
    assert!(t.next_region(1280, 720).is_none());
    t.track(&img).unwrap();
    assert_eq!(t.last_search(), Some(Search::FullFrame));
}

/// Odd frames, sizes that change between frames, degenerate predictions: errors, no panic.
#[test]
fn the_tracker_never_panics() {
    let mut t = tracker();
    let img = load_noisy(&broad_case("b0001_pos"));
    t.track(&img).unwrap();
    for (w, h) in [(0, 0), (1, 1), (15, 15), (16, 16), (3, 900), (640, 2)] {
        let e = t.track(&GrayImage::new(w, h));
        assert!(e.is_err());
    }
    t.track(&img).unwrap();
    t.set_prediction(&[Vector2::new(1e300, -1e300); 4]);
    let _ = t.track(&img);
    t.set_prediction(&[Vector2::new(10.0, 10.0); 4]);
    let _ = t.track(&img);
    t.set_prediction(&[
        Vector2::new(-5e4, -5e4),
        Vector2::new(5e4, -5e4),
        Vector2::new(5e4, 5e4),
        Vector2::new(-5e4, 5e4),
    ]);
    let _ = t.track(&img);
    assert!(matches!(
        t.track(&GrayImage::from_pixel(64, 64, image::Luma([7]))),
        Err(NotFound::NoContrast { .. })
    ));
    let region = Region::clipped(f64::NAN, -3.0, 1e12, f64::INFINITY, 100, 50);
    assert_eq!(
        (region.x, region.y, region.width, region.height),
        (0, 0, 100, 50)
    );
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// Rectangles of any grey on any background, some of them marker-sized squares.
    fn scene() -> impl Strategy<Value = GrayImage> {
        (
            16u32..200,
            16u32..150,
            proptest::collection::vec((0u32..200, 0u32..150, 1u32..40, 1u32..40, 0u8..=255), 0..12),
            0u8..=255,
        )
            .prop_map(|(w, h, rects, bg)| {
                GrayImage::from_fn(w, h, |x, y| {
                    let mut v = bg;
                    for &(rx, ry, rw, rh, c) in &rects {
                        if (rx..rx + rw).contains(&x) && (ry..ry + rh).contains(&y) {
                            v = c;
                        }
                    }
                    image::Luma([v])
                })
            })
    }

    fn coordinate() -> impl Strategy<Value = f64> {
        prop_oneof![
            -500.0..700.0f64,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(1e300),
            Just(-1e-300),
            Just(0.0)
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(100))]
        #[test]
        fn tracker_never_panics(
            frames in proptest::collection::vec(scene(), 1..4),
            prediction in proptest::collection::vec(coordinate(), 8),
        ) {
            let mut t = tracker();
            let img = load_noisy(&broad_case("b0001_pos"));
            let _ = t.track(&img);
            for (i, frame) in frames.iter().enumerate() {
                if i == 1 {
                    let p: Vec<Vector2<f64>> =
                        prediction.chunks(2).map(|c| Vector2::new(c[0], c[1])).collect();
                    t.set_prediction(&[p[0], p[1], p[2], p[3]]);
                }
                let _ = t.track(frame);
            }
        }
    }
}
