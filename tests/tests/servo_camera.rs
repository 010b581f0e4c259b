//! End to end: `hvs servo-camera --json` against ViSP 3.5's vpServo + vpSimulatorCamera runs
//! (control/tests/reference/visp_servo_camera.json): the same iterations, the same velocities.
#![allow(missing_docs, clippy::unwrap_used)]

use clap::Parser;
use serde_json::Value;

fn list(v: &Value) -> String {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| format!("{:?}", x.as_f64().unwrap()))
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn servo_camera_reproduces_visp() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../control/tests/reference/visp_servo_camera.json"
    );
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for (name, extra) in [
        ("ibvs_current", vec![]),
        ("ibvs_mean", vec!["--interaction", "mean"]),
        ("ibvs_desired", vec!["--interaction", "desired"]),
        ("ibvs_adaptive", vec!["--adaptive", "4,0.4,30"]),
    ] {
        let case = &doc[name];
        let (start, goal) = (
            format!("--start={}", list(&case["start"])),
            format!("--goal={}", list(&case["goal"])),
        );
        let mut args = vec![
            "hvs",
            "servo-camera",
            "--law",
            "ibvs",
            &start,
            &goal,
            "--json",
        ];
        args.extend(extra);
        let cli = hvs::cli::Cli::try_parse_from(args).unwrap();
        let mut out = Vec::new();
        hvs::run(&cli, &mut out).unwrap();
        let ours: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(ours["iterations"], case["iterations"], "{name}: iterations");
        assert_eq!(ours["converged"], true);
        let n = case["iterations"].as_u64().unwrap() as usize;
        for i in 0..n {
            let (a, b) = (&ours["trajectory"][i]["v"], &case["trajectory"][i]["v"]);
            for k in 0..6 {
                let d = (a[k].as_f64().unwrap() - b[k].as_f64().unwrap()).abs();
                assert!(
                    d < 1e-9,
                    "{name}: iteration {i}, velocity {k} differs by {d:e}"
                );
            }
        }
    }
}
