//! `hvs replay`: the vision part of an episode rerun offline on its recorded frames (a
//! directory `hvs run --frames` or `hvs robot --frames` wrote): the marker tracker, the lens
//! undistortion and the planar pose, frame by frame, as the servo loop runs them.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;
use hvs_control::robot::{Camera, Frame};
use hvs_control::vision::{DetectorConfig, MarkerTracker, PoseSettings, Search, solve_planar_pose};
use hvs_hardware::camera::FramesCamera;
use nalgebra::Isometry3;
use serde_json::json;

use crate::cli::ReplayArgs;
use crate::detect::{camera_model, read_marker};
use crate::frames::check_new_file;

/// The marker found in a frame: its four points (px, as detected), its pose and the pose's
/// reprojection error (px).
#[derive(Debug, Clone, PartialEq)]
struct Found {
    points: [nalgebra::Vector2<f64>; 4],
    camera_from_marker: Isometry3<f64>,
    reprojection_rms_px: f64,
}

/// What the replay of one frame gave.
#[derive(Debug, Clone, PartialEq)]
struct FrameResult {
    stamp_s: f64,
    sequence: u64,
    search: Option<Search>,
    /// The marker, or why not.
    found: Result<Found, String>,
    detect_ms: f64,
}

/// Runs `hvs replay`.
pub fn run(args: &ReplayArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let csv_path = args
        .out
        .clone()
        .unwrap_or_else(|| args.dir.join("replay.csv"));
    check_new_file(&csv_path, args.force)?;
    let marker = read_marker(args.vision.marker.as_deref())?;
    let size = FramesCamera::frame_size(&args.dir)?;
    let (k, distortion) = camera_model(
        &args.vision.intrinsics,
        args.vision.calibration.as_deref(),
        size,
        &format!("the recording {}", args.dir.display()),
    )?;
    let mut camera = FramesCamera::open(&args.dir, k, Instant::now())?.with_distortion(distortion);
    let mut tracker = MarkerTracker::new(marker.clone(), DetectorConfig::default());
    let mut previous_pose: Option<Isometry3<f64>> = None;
    let mut results = Vec::with_capacity(camera.len());
    let started = Instant::now();
    loop {
        let frame = if args.realtime {
            match camera.latest_frame() {
                Ok(Some(f)) => f,
                Ok(None) => {
                    std::thread::sleep(Duration::from_micros(500));
                    continue;
                }
                Err(_) if results.len() + camera.skipped() == camera.len() => break,
                Err(e) => return Err(e.into()),
            }
        } else {
            match camera.next_frame()? {
                Some(f) => f,
                None => break,
            }
        };
        results.push(replay_frame(
            &frame,
            &mut tracker,
            &mut previous_pose,
            &marker.centres,
            &k,
            distortion.as_ref(),
        ));
    }
    let wall_s = started.elapsed().as_secs_f64();
    write_csv(&csv_path, &results)?;

    let found = results.iter().filter(|r| r.found.is_ok()).count();
    let count = |want: fn(&Search) -> bool| {
        results
            .iter()
            .filter(|r| r.search.as_ref().is_some_and(want))
            .count()
    };
    let mut detect_ms: Vec<f64> = results.iter().map(|r| r.detect_ms).collect();
    detect_ms.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        detect_ms
            .get(((detect_ms.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let first_miss = results.iter().find_map(|r| match &r.found {
        Err(reason) => Some(json!({ "stamp_s": r.stamp_s, "reason": reason })),
        Ok(_) => None,
    });
    let summary = json!({
        "dir": args.dir.display().to_string(),
        "frames": camera.len(),
        "replayed": results.len(),
        "skipped": camera.skipped(),
        "realtime": args.realtime,
        "duration_s": camera.duration_s(),
        "wall_s": wall_s,
        "found": found,
        "searches": {
            "prediction": count(|s| matches!(s, Search::Prediction)),
            "region": count(|s| matches!(s, Search::Region(_))),
            "full_frame_after_region": count(|s| matches!(s, Search::FullFrameAfterRegion(_))),
            "full_frame": count(|s| matches!(s, Search::FullFrame)),
        },
        "detect_ms": { "median": quantile(0.5), "p95": quantile(0.95), "max": quantile(1.0) },
        "first_miss": first_miss,
        "csv": csv_path.display().to_string(),
    });
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&summary)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "replayed   {} of {} frames of {} ({:.2} s recorded, {:.2} s wall{})",
        results.len(),
        camera.len(),
        args.dir.display(),
        camera.duration_s(),
        wall_s,
        if args.realtime {
            format!(", at the recorded rate: {} skipped", camera.skipped())
        } else {
            String::new()
        }
    )?;
    writeln!(
        out,
        "marker     found in {found} ({:.1} %); searches: {} from the prediction, {} in a region, \
         {} whole frames after a region, {} whole frames",
        100.0 * found as f64 / results.len().max(1) as f64,
        summary["searches"]["prediction"],
        summary["searches"]["region"],
        summary["searches"]["full_frame_after_region"],
        summary["searches"]["full_frame"],
    )?;
    writeln!(
        out,
        "detection  median {:.2} ms, p95 {:.2} ms, max {:.2} ms a frame",
        quantile(0.5),
        quantile(0.95),
        quantile(1.0)
    )?;
    if let Some(miss) = &summary["first_miss"].as_object() {
        writeln!(
            out,
            "first miss at {:.2} s: {}",
            miss["stamp_s"].as_f64().unwrap_or(f64::NAN),
            miss["reason"].as_str().unwrap_or_default()
        )?;
    }
    writeln!(out, "  wrote {}", csv_path.display())?;
    Ok(())
}

/// The tracker, the undistortion and the pose on one frame, as the servo loop's measurement.
fn replay_frame(
    frame: &Frame,
    tracker: &mut MarkerTracker,
    previous_pose: &mut Option<Isometry3<f64>>,
    centres: &[nalgebra::Vector2<f64>],
    k: &hvs_control::camera::Intrinsics,
    distortion: Option<&hvs_control::distortion::Distortion>,
) -> FrameResult {
    let clock = Instant::now();
    let tracked = tracker.track(&frame.image);
    let detect_ms = clock.elapsed().as_secs_f64() * 1e3;
    let found = tracked.map_err(|e| e.to_string()).and_then(|found| {
        let ideal = match distortion {
            None => Some(found.points),
            Some(d) => d.undistort_pixels(k, &found.points),
        }
        .ok_or("a detected point lies where the lens model does not invert")?;
        let pose = solve_planar_pose(
            centres,
            &ideal,
            k,
            previous_pose.as_ref(),
            &PoseSettings::default(),
        )
        .map_err(|e| e.to_string())?;
        *previous_pose = Some(pose.camera_from_marker);
        Ok(Found {
            points: found.points,
            camera_from_marker: pose.camera_from_marker,
            reprojection_rms_px: pose.reprojection_rms_px,
        })
    });
    FrameResult {
        stamp_s: frame.stamp_secs,
        sequence: frame.sequence,
        search: tracker.last_search(),
        found,
        detect_ms,
    }
}

fn write_csv(path: &std::path::Path, results: &[FrameResult]) -> anyhow::Result<()> {
    let mut text = String::from(
        "stamp_s,sequence,found,search,u0,v0,u1,v1,u2,v2,u3,v3,tx,ty,tz,rx,ry,rz,\
         reprojection_rms_px,detect_ms,reason\n",
    );
    for r in results {
        let search = match r.search {
            Some(Search::Prediction) => "prediction",
            Some(Search::Region(_)) => "region",
            Some(Search::FullFrameAfterRegion(_)) => "full_frame_after_region",
            Some(Search::FullFrame) => "full_frame",
            None => "",
        };
        let (found, values, reason) = match &r.found {
            Ok(f) => {
                let t = f.camera_from_marker.translation.vector;
                let w = f.camera_from_marker.rotation.scaled_axis();
                let mut v: Vec<f64> = f.points.iter().flat_map(|p| [p.x, p.y]).collect();
                v.extend([t.x, t.y, t.z, w.x, w.y, w.z, f.reprojection_rms_px]);
                let v: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
                (1, v.join(","), String::new())
            }
            // Reasons are quoted: they may hold commas.
            Err(reason) => (
                0,
                ",".repeat(14),
                format!("\"{}\"", reason.replace('"', "'")),
            ),
        };
        text.push_str(&format!(
            "{},{},{found},{search},{values},{:.3},{reason}\n",
            r.stamp_s, r.sequence, r.detect_ms
        ));
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}
