//! The crates' layering: the runtime, which runs on the robot's computer, has no physics, no GPU,
//! no simulator and no protocol in its dependency tree (`docs/architecture.md`).
#![allow(missing_docs, clippy::unwrap_used)]

use std::process::Command;

#[test]
fn the_runtime_depends_on_neither_physics_nor_gpu_nor_the_simulator() {
    let o = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "--locked",
            "-e",
            "normal",
            "-p",
            "hvs-runtime",
        ])
        .arg("--manifest-path")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.toml"))
        .output()
        .unwrap();
    let tree = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tree.contains("hvs-control"), "{tree}");
    for banned in [
        "rapier3d",
        "parry3d",
        "wgpu",
        "hvs-sim",
        "hvs-hardware",
        "rustdds",
    ] {
        assert!(
            !tree.lines().any(|l| l.contains(&format!(" {banned} v"))),
            "hvs-runtime depends on {banned}:\n{tree}"
        );
    }
}
