//! End to end: `hvs inspect --json` from the command line down to the numbers, against the
//! Pinocchio reference in control/tests/reference/kinematics.json.
#![allow(missing_docs, clippy::unwrap_used)]

use clap::Parser;
use serde_json::Value;

fn flatten(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(items) => items.iter().flat_map(flatten).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn inspect_json_matches_pinocchio_for_every_reference_case() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../control/tests/reference/kinematics.json"
    );
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for (i, case) in doc["cases"].as_array().unwrap().iter().enumerate() {
        let join = |v: &Value| {
            flatten(v)
                .iter()
                .map(|x| format!("{x:?}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        let q = format!("--q={}", join(&case["q"]));
        let base = format!("--base={}", join(&case["base"]));
        let cli = hvs::cli::Cli::try_parse_from(["hvs", "inspect", &q, &base, "--json"]).unwrap();
        let mut out = Vec::new();
        hvs::run(&cli, &mut out).unwrap();
        let ours: Value = serde_json::from_slice(&out).unwrap();
        for key in [
            "flange_in_arm_base",
            "arm_jacobian",
            "gripper_in_world",
            "global_jacobian",
            "camera_in_world",
            "singular_values",
        ] {
            let (a, b) = (flatten(&ours[key]), flatten(&case[key]));
            assert_eq!(a.len(), b.len(), "case {i}: {key} shape");
            let d = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(
                d < 1e-9,
                "case {i} ({}): {key} differs from Pinocchio by {d:e}",
                case["kind"]
            );
        }
    }
}
