//! Marker detection on a 1280x720 frame (whole frame, and tracked in a region of interest) and
//! the planar pose solve from four points.
#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hvs_control::camera::Intrinsics;
use hvs_control::vision::{
    DetectorConfig, MarkerModel, MarkerTracker, PoseSettings, Search, TrackerConfig, detect,
    solve_planar_pose,
};
use image::GrayImage;

fn image(name: &str) -> GrayImage {
    let path = format!(
        "{}/tests/vision/images/{name}.png",
        env!("CARGO_MANIFEST_DIR")
    );
    image::open(path).unwrap().to_luma8()
}

/// `img` moved by (dx, dy) pixels, the uncovered border filled with the nearest edge pixels.
fn shifted(img: &GrayImage, dx: i64, dy: i64) -> GrayImage {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    GrayImage::from_fn(img.width(), img.height(), |x, y| {
        let sx = (i64::from(x) - dx).clamp(0, w - 1);
        let sy = (i64::from(y) - dy).clamp(0, h - 1);
        *img.get_pixel(sx as u32, sy as u32)
    })
}

fn bench(c: &mut Criterion) {
    let marker = MarkerModel::default();
    let config = DetectorConfig::default();
    for name in [
        "clean_1.0m_yaw30",
        "clean_goal_0.40m_frontal",
        "hard_clutter_1.2m",
        "clean_3.5m",
    ] {
        let img = image(name);
        c.bench_function(&format!("detect_1280x720_{name}"), |b| {
            b.iter(|| detect(black_box(&img), &marker, &config).unwrap());
        });
        // The same frame again, with the previous detection as the prior: refined from the
        // expected corners, and (with that skipped) searched in the region around them.
        for (path, direct) in [("prediction", true), ("region", false)] {
            let tracking = TrackerConfig {
                refine_expected_corners: direct,
                ..TrackerConfig::default()
            };
            let mut tracker = MarkerTracker::with_config(marker.clone(), config, tracking);
            tracker.track(&img).unwrap();
            c.bench_function(&format!("track_1280x720_{path}_{name}"), |b| {
                b.iter(|| {
                    let found = tracker.track(black_box(&img)).unwrap();
                    assert!(match tracker.last_search() {
                        Some(Search::Prediction) => direct,
                        Some(Search::Region(_)) => !direct,
                        _ => false,
                    });
                    found
                });
            });
        }
    }
    // No marker at all: every scale and threshold is tried, at full resolution too.
    let blank = image("neg_blank_board");
    c.bench_function("detect_1280x720_no_marker", |b| {
        b.iter(|| detect(black_box(&blank), &marker, &config).unwrap_err());
    });
    // Ten frames of a marker moving 6 px right and 2 px down per frame: one whole-frame
    // detection, two in the region (the velocity is not known yet), then seven from the
    // expected corners.
    let base = image("clean_1.0m_yaw30");
    let frames: Vec<GrayImage> = (0..10).map(|i| shifted(&base, 6 * i, 2 * i)).collect();
    c.bench_function("track_1280x720_sequence_10_frames", |b| {
        b.iter(|| {
            let mut tracker = MarkerTracker::new(marker.clone(), config);
            for frame in &frames {
                tracker.track(black_box(frame)).unwrap();
            }
            assert_eq!(tracker.last_search(), Some(Search::Prediction));
        });
    });
    let k = Intrinsics::default();
    let found = detect(&image("clean_1.0m_yaw30"), &marker, &config).unwrap();
    let settings = PoseSettings::default();
    c.bench_function("planar_pose_4_points", |b| {
        b.iter(|| {
            solve_planar_pose(
                &marker.centres,
                black_box(&found.points),
                &k,
                None,
                &settings,
            )
            .unwrap()
        });
    });
    let previous = solve_planar_pose(&marker.centres, &found.points, &k, None, &settings)
        .unwrap()
        .camera_from_marker;
    c.bench_function("planar_pose_4_points_tracking", |b| {
        b.iter(|| {
            solve_planar_pose(
                &marker.centres,
                black_box(&found.points),
                &k,
                Some(&previous),
                &settings,
            )
            .unwrap()
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
