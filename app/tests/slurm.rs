//! The batch on a real Slurm cluster (Debian's slurm-wlm, single node, loopback): the shards as
//! an array job (`deploy/slurm/batch.sbatch`), a dependent merge job, and the merged records and
//! report equal to a serial run of the same batch.
//!
//! Needs a running cluster and `SLURM_CONF` exported, which `.ci/run` provides
//! (`deploy/slurm/local-cluster.sh start DIR`); so it is ignored by a plain `cargo test`:
//! `cargo test -p hvs --test slurm -- --ignored`.
#![allow(missing_docs, clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

use serde_json::Value;

const SMALL: &str = r#"name = "slurm"
[camera]
intrinsics = [350.0, 350.0, 320.0, 180.0]
size = [640, 360]
[servo]
timeout = 3.0
[randomize]
start.distance = { uniform = [2.0, 2.8] }
start.bearing = { uniform = [-0.5, 0.5] }
camera.image_std = { uniform = [1.0, 3.0] }
"#;

fn records(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let mut r: Value = serde_json::from_str(l).unwrap();
            r.as_object_mut().unwrap().remove("wall_s");
            r
        })
        .collect()
}

#[test]
#[ignore = "needs a Slurm cluster: run by .ci/run"]
fn a_batch_as_a_slurm_array_job_equals_the_serial_batch() {
    let conf =
        std::env::var("SLURM_CONF").expect("SLURM_CONF: start deploy/slurm/local-cluster.sh");
    let cluster = Path::new(&conf).parent().unwrap().to_owned();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned();
    let dir = std::env::temp_dir().join(format!("hvs-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("small.toml");
    std::fs::write(&scenario, SMALL).unwrap();
    let out = dir.join("out");
    let hvs = env!("CARGO_BIN_EXE_hvs");
    let submit = Command::new("bash")
        .arg(root.join("deploy/slurm/batch.sbatch"))
        .arg(&out)
        .arg("4")
        .arg(&scenario)
        .args(["--runs", "6", "--seed", "11"])
        .env("HVS", hvs)
        .env("HVS_CPUS", "1")
        .env("WGPU_BACKEND", "gl")
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&submit.stdout).into_owned();
    assert!(
        submit.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&submit.stderr)
    );
    // "array job A (4 shards), merge job M; ..."
    let ids: Vec<&str> = said
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .collect();
    let (array, merge) = (ids[0], ids[2]);
    let wait = Command::new("bash")
        .arg(root.join("deploy/slurm/local-cluster.sh"))
        .arg("wait")
        .arg(&cluster)
        .args([array, merge])
        .env("LOCAL_SLURM_WAIT_TIMEOUT", "600")
        .output()
        .unwrap();
    assert!(
        wait.status.success(),
        "jobs failed: {}{}",
        String::from_utf8_lossy(&wait.stdout),
        String::from_utf8_lossy(&wait.stderr)
    );
    for i in 0..4 {
        assert!(
            out.join(format!("episodes.shard-{i}-of-4.jsonl")).exists(),
            "shard {i}"
        );
    }
    let serial = dir.join("serial");
    let o = Command::new(hvs)
        .arg("batch")
        .arg(&scenario)
        .args(["--runs", "6", "--seed", "11", "--jobs", "1", "--out"])
        .arg(&serial)
        .env("WGPU_BACKEND", "gl")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let merged = records(&out.join("episodes.jsonl"));
    assert_eq!(merged.len(), 6);
    assert_eq!(merged, records(&serial.join("episodes.jsonl")));
    let report = |d: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap()
    };
    assert_eq!(report(&out), report(&serial));
    let _ = std::fs::remove_dir_all(&dir);
}
