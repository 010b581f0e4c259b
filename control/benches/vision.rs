//! Marker detection on a 1280x720 frame and the planar pose solve from four points.
#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hvs_control::camera::Intrinsics;
use hvs_control::vision::{DetectorConfig, MarkerModel, PoseSettings, detect, solve_planar_pose};

fn image(name: &str) -> image::GrayImage {
    let path = format!(
        "{}/tests/vision/images/{name}.png",
        env!("CARGO_MANIFEST_DIR")
    );
    image::open(path).unwrap().to_luma8()
}

fn bench(c: &mut Criterion) {
    let marker = MarkerModel::default();
    let config = DetectorConfig::default();
    for name in [
        "clean_1.0m_yaw30",
        "clean_goal_0.40m_frontal",
        "hard_clutter_1.2m",
    ] {
        let img = image(name);
        c.bench_function(&format!("detect_1280x720_{name}"), |b| {
            b.iter(|| detect(black_box(&img), &marker, &config).unwrap());
        });
    }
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
