//! `hvs run --rrd`: the recording is written, re-read with Rerun's own decoder, and holds the
//! documented entities over the episode's whole simulated time.
#![allow(missing_docs, clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use re_sdk::external::re_log_encoding::DecoderApp;
use re_sdk::log::{Chunk, LogMsg};
use re_sdk_types::archetypes::{EncodedImage, Scalars};
use re_sdk_types::components::{Blob, Scalar};

fn hvs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hvs"))
        .args(args)
        .env(
            "WGPU_BACKEND",
            std::env::var("WGPU_BACKEND").unwrap_or("gl".into()),
        )
        .output()
        .unwrap()
}

/// One test at a time: `a_robot_run_is_recorded` runs a real-time loop (in a debug build) that
/// falls behind with an episode beside it on 2 cores.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hvs-rrd-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// What one entity holds in a recording.
#[derive(Debug, Default)]
struct Entity {
    static_rows: usize,
    /// Times of its temporal rows on `sim_time` (s), sorted.
    times: Vec<f64>,
    /// The components logged, by identifier.
    components: std::collections::BTreeSet<String>,
}

/// The recording's entities, the timelines seen, and its camera frames' JPEG bytes.
struct Recording {
    entities: BTreeMap<String, Entity>,
    timelines: std::collections::BTreeSet<String>,
    images: Vec<Vec<u8>>,
    /// Each scalar entity's `(sim_time, value)` rows, sorted by time.
    scalars: BTreeMap<String, Vec<(f64, f64)>>,
}

fn read(path: &Path) -> Recording {
    let file = std::fs::File::open(path).unwrap();
    let mut rec = Recording {
        entities: BTreeMap::new(),
        timelines: Default::default(),
        images: Vec::new(),
        scalars: BTreeMap::new(),
    };
    let blob = EncodedImage::descriptor_blob().component;
    let scalar = Scalars::descriptor_scalars().component;
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        let LogMsg::ArrowMsg(_, arrow) = msg.unwrap() else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
        let e = rec
            .entities
            .entry(chunk.entity_path().to_string())
            .or_default();
        for d in chunk.component_descriptors() {
            e.components.insert(d.component.to_string());
        }
        if chunk.is_static() {
            e.static_rows += chunk.num_rows();
        }
        for (name, column) in chunk.timelines() {
            rec.timelines.insert(name.to_string());
            if name.as_str() == "sim_time" {
                e.times
                    .extend(column.times_raw().iter().map(|&ns| ns as f64 * 1e-9));
            }
        }
        if let Some((_, column)) = chunk
            .timelines()
            .iter()
            .find(|(name, _)| name.as_str() == "sim_time")
            && chunk.component_descriptors().any(|d| d.component == scalar)
        {
            let rows = rec
                .scalars
                .entry(chunk.entity_path().to_string())
                .or_default();
            for (&ns, values) in column
                .times_raw()
                .iter()
                .zip(chunk.iter_component::<Scalar>(scalar))
            {
                rows.extend(values.iter().map(|v| (ns as f64 * 1e-9, v.0.0)));
            }
        }
        if chunk.entity_path().to_string() == "/world/camera/image" {
            for blobs in chunk.iter_component::<Blob>(blob) {
                rec.images.extend(blobs.iter().map(|b| b.to_vec()));
            }
        }
    }
    for e in rec.entities.values_mut() {
        e.times.sort_by(f64::total_cmp);
    }
    for rows in rec.scalars.values_mut() {
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    rec
}

/// The times (s) of run.csv's rows.
fn csv_times(dir: &Path) -> Vec<f64> {
    std::fs::read_to_string(dir.join("run.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

const ENTITIES: [&str; 38] = [
    "/world",
    "/world/base",
    "/world/base/chassis_link",
    "/world/base/left_wheel_link",
    "/world/base/right_wheel_link",
    "/world/base/shoulder_link",
    "/world/base/upper_arm_link",
    "/world/base/forearm_link",
    "/world/base/wrist_1_link",
    "/world/base/wrist_2_link",
    "/world/base/wrist_3_link",
    "/world/base/left_finger_link",
    "/world/base/right_finger_link",
    "/world/scene/ground",
    "/world/scene/board",
    "/world/scene/table",
    "/world/scene/bottle",
    "/world/scene/marker",
    "/world/gripper",
    "/world/camera",
    "/world/camera/image",
    "/world/camera/detected",
    "/world/camera/desired",
    "/world/paths/gripper_true",
    "/world/paths/gripper_filtered",
    "/world/paths/gripper_camera",
    "/world/paths/base",
    "/command/theta_dot_1",
    "/command/theta_dot_6",
    "/command/omega",
    "/command/v",
    "/error/position",
    "/error/rotation",
    "/error/pixel",
    "/error/lyapunov",
    "/error/true_distance",
    "/phase",
    "/command/theta_dot_3",
];

/// A short episode at a small image size: every documented entity is there, on `sim_time`
/// only, from 0 to the episode's end, one row per control period (and per frame); the frames
/// are JPEGs of the scenario's size; the file is not replaced without --force.
#[test]
fn a_recording_holds_the_episode_on_the_simulation_clock() {
    let _serial = serial();
    let dir = temp_dir("short");
    let scenario = dir.join("small.toml");
    std::fs::write(
        &scenario,
        "[camera]\nintrinsics = [350.0, 350.0, 320.0, 180.0]\nsize = [640, 360]\n\
         [servo]\ntimeout = 2.0\n",
    )
    .unwrap();
    let out = dir.join("out");
    let rrd = dir.join("episode.rrd");
    let o = hvs(&["run", &s(&scenario), "--out", &s(&out), "--rrd", &s(&rrd)]);
    // The episode times out (exit 1), its files written all the same.
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("episode.rrd"), "{stdout}");

    let rec = read(&rrd);
    for name in ENTITIES {
        assert!(
            rec.entities.contains_key(name),
            "{name} missing; the recording has {:?}",
            rec.entities.keys().collect::<Vec<_>>()
        );
    }
    assert_eq!(
        rec.timelines.iter().collect::<Vec<_>>(),
        ["sim_time"],
        "only the simulation clock"
    );

    let periods = csv_times(&out);
    assert_eq!(periods.len(), 20, "2 s at 0.1 s");
    // One row per period for the sample's series, at the periods' times.
    for name in [
        "/command/v",
        "/error/true_distance",
        "/world/camera/desired",
    ] {
        let times = &rec.entities[name].times;
        assert_eq!(times.len(), periods.len(), "{name}");
        for (a, b) in times.iter().zip(&periods) {
            assert!((a - b).abs() < 1e-9, "{name}: {a} vs {b}");
        }
    }
    // The world is posed at every period's start and at the end (2 s).
    for name in [
        "/world/base",
        "/world/base/wrist_3_link",
        "/world/scene/bottle",
        "/world/camera",
    ] {
        let times = &rec.entities[name].times;
        assert_eq!(times.len(), periods.len() + 1, "{name}");
        assert_eq!(times[0], 0.0, "{name}");
        assert!(
            (times[times.len() - 1] - 2.0).abs() < 1e-9,
            "{name}: {times:?}"
        );
    }
    // Fixed bodies and shapes are static.
    for name in [
        "/world/scene/ground",
        "/world/scene/table",
        "/world/scene/marker",
    ] {
        let e = &rec.entities[name];
        assert!(e.times.is_empty() && e.static_rows > 0, "{name}: {e:?}");
        assert!(e.components.contains("Mesh3D:vertex_positions"), "{name}");
    }
    assert!(
        rec.entities["/world/base/shoulder_link"]
            .components
            .contains("Mesh3D:vertex_positions")
    );
    assert!(
        rec.entities["/world/camera"]
            .components
            .contains("Pinhole:image_from_camera")
    );

    // A frame per period (10 Hz), each a JPEG of the scenario's size.
    assert_eq!(
        rec.entities["/world/camera/image"].times.len(),
        periods.len()
    );
    assert_eq!(rec.images.len(), periods.len());
    let first =
        image::load_from_memory_with_format(&rec.images[0], image::ImageFormat::Jpeg).unwrap();
    assert_eq!((first.width(), first.height()), (640, 360));
    // The phase from the start; the marker is seen, so the estimates' paths grow.
    assert_eq!(rec.entities["/phase"].times.first(), Some(&0.0));
    for name in [
        "/world/paths/gripper_filtered",
        "/world/paths/gripper_camera",
    ] {
        let times = &rec.entities[name].times;
        assert!(times.len() > periods.len() / 2, "{name}: {times:?}");
    }

    let o = hvs(&[
        "run",
        &s(&scenario),
        "--out",
        &s(&dir.join("again")),
        "--rrd",
        &s(&rrd),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("exists; pass --force") && !err.contains("panicked"),
        "{err}"
    );
    assert!(
        !dir.join("again").exists(),
        "a refused run wrote its outputs"
    );
    let o = hvs(&[
        "run",
        &s(&scenario),
        "--out",
        &s(&dir.join("again")),
        "--rrd",
        &s(&rrd),
        "--force",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));

    // A file that cannot be created: a clear error before the episode runs.
    let missing = dir.join("no-such-dir").join("x.rrd");
    let o = hvs(&[
        "run",
        &s(&scenario),
        "--out",
        &s(&dir.join("third")),
        "--rrd",
        &s(&missing),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("cannot record to") && !err.contains("panicked"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The default episode (1280x720 frames at 10 Hz, until the bottle is lifted) records in under
/// 40 MB.
#[test]
fn the_default_episode_records_in_under_40_mb() {
    let _serial = serial();
    let dir = temp_dir("default");
    let rrd = dir.join("default.rrd");
    let o = hvs(&["run", "--out", &s(&dir.join("out")), "--rrd", &s(&rrd)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bytes = std::fs::metadata(&rrd).unwrap().len();
    assert!(bytes < 40_000_000, "{bytes} bytes");
    let rec = read(&rrd);
    let periods = csv_times(&dir.join("out")).len();
    assert_eq!(rec.images.len(), periods);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `hvs batch --rrd-on-failure`: every failed episode (all of this batch's: 1.5 s episodes time
/// out) is recorded again in DIR/recordings/METHOD-K.rrd, the same episode as its record says
/// (its last true distance to the grasp pose), and the batch's line names the file.
#[test]
fn a_batch_records_its_failed_episodes() {
    let _serial = serial();
    let dir = temp_dir("batch");
    let scenario = dir.join("small.toml");
    std::fs::write(
        &scenario,
        "name = \"small\"\n[camera]\nintrinsics = [350.0, 350.0, 320.0, 180.0]\n\
         size = [640, 360]\n[servo]\ntimeout = 1.5\n[randomize]\n\
         start.distance = { uniform = [2.0, 2.8] }\nstart.bearing = { uniform = [-0.5, 0.5] }\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = hvs(&[
        "batch",
        &s(&scenario),
        "--runs",
        "2",
        "--methods",
        "hvs,pbvs",
        "--out",
        &s(&out),
        "--rrd-on-failure",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let records: Vec<serde_json::Value> = std::fs::read_to_string(out.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(records.len(), 4);
    for r in &records {
        assert_eq!(r["outcome"], "timeout", "{r}");
        let name = format!(
            "{}-{:06}.rrd",
            r["method"].as_str().unwrap(),
            r["index"].as_u64().unwrap()
        );
        let path = out.join("recordings").join(&name);
        assert!(
            stdout.contains(&format!(
                "recording of a failed episode: {}",
                path.display()
            )),
            "{stdout}"
        );
        let rec = read(&path);
        for entity in ENTITIES {
            assert!(
                rec.entities.contains_key(entity),
                "{name}: {entity} missing"
            );
        }
        let distance = &rec.scalars["/error/true_distance"];
        assert_eq!(distance.len(), 15, "{name}: 1.5 s at 0.1 s");
        let (t, last) = distance[distance.len() - 1];
        assert!((t - 1.4).abs() < 1e-9, "{name}: {t}");
        let recorded = r["final_true_distance_m"].as_f64().unwrap();
        assert!(
            (last - recorded).abs() < 1e-9,
            "{name}: the recording ends {last} m from the grasp pose, the record {recorded} m"
        );
    }
    // The two episodes started apart, so the recordings are of different episodes.
    let first = read(&out.join("recordings").join("hvs-000000.rrd"));
    let second = read(&out.join("recordings").join("hvs-000001.rrd"));
    assert_ne!(
        first.scalars["/error/true_distance"][0],
        second.scalars["/error/true_distance"][0]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `hvs robot --rrd`: a dry run against `hvs emulate ur --sim` (both binaries) records the
/// local world the UR's joints are mirrored in, a sample per period, the simulator's frames and
/// the stop; an existing file is refused before anything connects.
#[test]
fn a_robot_run_is_recorded() {
    let _serial = serial();
    let dir = temp_dir("robot");
    let (mut emulator, _, ports) = common::spawn_ur_emulator(30);
    let config = dir.join("robot.toml");
    std::fs::write(
        &config,
        format!(
            // A debug build on a loaded 2-core machine: the state may be 150 ms old (as in
            // tests/robot.rs).
            "{}[safety]\nstale_state_s = 0.15\n",
            ports.arm_section()
        ),
    )
    .unwrap();
    let rrd = dir.join("robot.rrd");
    let robot = |out: &str| {
        hvs(&[
            "robot",
            "--config",
            &s(&config),
            "--dry-run",
            "--duration",
            "1",
            "--out",
            &s(&dir.join(out)),
            "--rrd",
            &s(&rrd),
        ])
    };
    let o = robot("out");
    let refused = robot("again");
    let _ = emulator.kill();
    let _ = emulator.wait();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}{}", stderr(&o));
    assert!(
        stdout.contains(&format!("recorded {}", rrd.display())) && stdout.contains("10 periods"),
        "{stdout}"
    );
    let rec = read(&rrd);
    for name in ENTITIES {
        assert!(rec.entities.contains_key(name), "{name} missing");
    }
    let periods = csv_times(&dir.join("out"));
    assert_eq!(periods.len(), 10, "1 s at 0.1 s");
    for name in [
        "/command/v",
        "/error/true_distance",
        "/world/base/wrist_3_link",
    ] {
        let times = &rec.entities[name].times;
        assert_eq!(times.len(), periods.len(), "{name}");
        for (a, b) in times.iter().zip(&periods) {
            assert!((a - b).abs() < 1e-6, "{name}: {a} vs {b}");
        }
    }
    assert_eq!(rec.images.len(), periods.len(), "a frame per period");
    assert_eq!(refused.status.code(), Some(2));
    let err = stderr(&refused);
    assert!(err.contains("exists; pass --force"), "{err}");
    assert!(
        !dir.join("again").exists(),
        "a refused run wrote its outputs"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
