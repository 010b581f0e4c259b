//! `free_camera` against ViSP 3.5's vpServo + vpSimulatorCamera on the same runs.
//! Data: control/tests/reference/visp_servo_camera.json, made by visp_servo_camera.cpp.

use hvs_control::free_camera::FreeCameraServo;
use hvs_control::gain::{AdaptiveGain, Gain};
use hvs_control::ibvs::Ibvs;
use hvs_control::interaction::InteractionMatrixMode;
use hvs_control::law::ServoLaw;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::{json_rows, load, num, rows_of, vector};

fn pose(v: &serde_json::Value) -> Isometry3<f64> {
    let p = vector(v);
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(p[3], p[4], p[5])),
    )
}

#[test]
fn free_camera_ibvs_matches_visp_iteration_by_iteration() {
    let doc = load("visp_servo_camera.json");
    for (name, mode, adaptive) in [
        ("ibvs_current", InteractionMatrixMode::Current, false),
        ("ibvs_mean", InteractionMatrixMode::Mean, false),
        ("ibvs_desired", InteractionMatrixMode::Desired, false),
        ("ibvs_adaptive", InteractionMatrixMode::Current, true),
    ] {
        let case = &doc[name];
        let gain = if adaptive {
            Gain::Adaptive(AdaptiveGain::new(4.0, 0.4, 30.0).unwrap())
        } else {
            Gain::Constant(0.5)
        };
        let servo = FreeCameraServo {
            law: ServoLaw::Ibvs(Ibvs {
                gain,
                interaction: mode,
                ..Ibvs::default()
            }),
            square_side: num(&doc["square_side"]),
            dt_secs: num(&doc["dt"]),
            stop_e2: num(&doc["stop_e2"]),
            max_iterations: 2000,
        };
        let run = servo.run(&pose(&case["start"]), &pose(&case["goal"]));
        let visp_iterations = case["iterations"].as_u64().unwrap() as usize;
        assert_eq!(run.iterations, visp_iterations, "{name}: iterations");
        assert!(run.converged);
        let visp = case["trajectory"].as_array().unwrap();
        let mut worst = 0.0f64;
        for (i, (ours, theirs)) in run
            .trajectory
            .iter()
            .zip(visp)
            .enumerate()
            .take(visp_iterations)
        {
            let d = (ours.camera_twist
                - nalgebra::Vector6::from_iterator(vector(&theirs["v"]).iter().copied()))
            .amax();
            worst = worst.max(d);
            assert!(d < 1e-9, "{name}: iteration {i}: velocity differs by {d:e}");
        }
        let last = run
            .trajectory
            .last()
            .unwrap()
            .camera_from_object
            .to_homogeneous();
        let d = rows_of(&last)
            .iter()
            .zip(json_rows(&case["final_camera_from_object"]))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-9, "{name}: final pose differs by {d:e}");
        eprintln!(
            "{name}: {} iterations as ViSP, velocities within {worst:.1e}",
            run.iterations
        );
    }
}

#[test]
fn free_camera_pbvs_and_hybrid_converge() {
    let start = Isometry3::from_parts(
        Translation3::new(0.05, -0.03, 0.9),
        UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.15, 0.4)),
    );
    let goal = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::identity());
    let off_line = |run: &hvs_control::free_camera::FreeCameraRun| {
        let centre = |p: &Isometry3<f64>| p.inverse().translation.vector;
        let (a, b) = (centre(&start), centre(&goal));
        run.trajectory
            .iter()
            .map(|s| (centre(&s.camera_from_object) - a).cross(&(b - a)).norm() / (b - a).norm())
            .fold(0.0, f64::max)
    };
    for law in [
        ServoLaw::Pbvs(hvs_control::pbvs::Pbvs {
            gain: Gain::Constant(0.5),
            ..Default::default()
        }),
        ServoLaw::Hybrid {
            pbvs: hvs_control::pbvs::Pbvs {
                gain: Gain::Constant(0.25),
                ..Default::default()
            },
            ibvs: Ibvs {
                gain: Gain::Constant(0.25),
                ..Ibvs::default()
            },
        },
    ] {
        let servo = |dt_secs| FreeCameraServo {
            law,
            square_side: 0.2,
            dt_secs,
            stop_e2: 1e-4,
            max_iterations: 20000,
        };
        let run = servo(0.04).run(&start, &goal);
        assert!(run.converged, "{law:?} did not converge");
        eprintln!("{law:?}: {} iterations", run.iterations);
        // PBVS moves the camera centre along the straight line to the goal's in continuous time;
        // each step integrates a constant body twist (a screw), which bends the path by about
        // |v||ω|dt²/2, so the deviation must shrink with dt.
        if matches!(law, ServoLaw::Pbvs(_)) {
            let (coarse, fine) = (off_line(&run), off_line(&servo(0.004).run(&start, &goal)));
            eprintln!(
                "PBVS off the straight line: {coarse:.2e} m at dt 0.04 s, {fine:.2e} m at dt 0.004 s"
            );
            assert!(
                coarse < 5e-4 && fine < coarse / 5.0,
                "not a straight line: {coarse} / {fine}"
            );
        }
    }
}
