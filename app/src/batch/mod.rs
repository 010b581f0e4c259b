//! `hvs batch`: many episodes of a randomized scenario (its `[randomize]`), each with every law
//! asked for, on worker threads; one JSON record per episode, written as it finishes (a killed
//! batch resumes where it stopped); reports a CI job can gate on. `--shard I/K` runs a part of
//! the batch (for an array job on a cluster), and `hvs merge` puts the parts together.

use std::collections::{BTreeSet, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::mpsc;

use anyhow::{Context, bail};
use hvs_control::kinematics::{LinkNames, MobileManipulator, default_robot};
use hvs_sim::render::Renderer;
use hvs_sim::{Episode, EpisodeOptions, EpisodeResult, Method, Scenario};
use indicatif::{ProgressBar, ProgressStyle};

use crate::Outcome;
use crate::cli::BatchArgs;
use crate::frames::FrameWriter;

pub mod merge;
pub mod plots;
pub mod record;
pub mod report;

use record::{EpisodeRecord, Manifest, RecordWriter};

/// The batch files a directory holds besides the records and the manifest.
pub const REPORT_FILES: [&str; 6] = [
    "report.json",
    "report.md",
    "junit.xml",
    "starts.png",
    "time_to_grasp.png",
    "cells.png",
];

/// The scenario of a batch and its text (kept in the manifest, so a merge needs no file).
pub fn load_batch_scenario(path: Option<&Path>) -> anyhow::Result<(Scenario, String, String)> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("scenario {}: cannot read", p.display()))?;
            let name = p.display().to_string();
            Ok((Scenario::from_toml(&text, &name)?, text, name))
        }
        None => Ok((
            Scenario::from_toml(
                hvs_assets::BATCH_SCENARIO_TOML,
                hvs_assets::BATCH_SCENARIO_TOML_NAME,
            )?,
            hvs_assets::BATCH_SCENARIO_TOML.to_owned(),
            String::new(),
        )),
    }
}

/// The kinematic model the draws check the start view with.
pub fn model() -> anyhow::Result<MobileManipulator> {
    Ok(MobileManipulator::from_urdf(
        &default_robot(),
        &LinkNames::default(),
    )?)
}

/// `I/K`, or `env`: Slurm's array variables, or a Kubernetes Indexed Job's index with `count`.
pub fn parse_shard(
    spec: &str,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> anyhow::Result<[u64; 2]> {
    let number = |name: &str, v: &str| -> anyhow::Result<u64> {
        v.trim()
            .parse::<u64>()
            .with_context(|| format!("{name} = `{v}` is not a whole number"))
    };
    let [i, k] = if spec == "env" {
        if let Some(id) = env("SLURM_ARRAY_TASK_ID") {
            let id = number("SLURM_ARRAY_TASK_ID", &id)?;
            let min = env("SLURM_ARRAY_TASK_MIN")
                .map(|v| number("SLURM_ARRAY_TASK_MIN", &v))
                .transpose()?
                .unwrap_or(0);
            let k = match (env("SLURM_ARRAY_TASK_COUNT"), count) {
                (Some(v), _) => number("SLURM_ARRAY_TASK_COUNT", &v)?,
                (None, Some(k)) => k,
                (None, None) => bail!(
                    "--shard env: SLURM_ARRAY_TASK_ID is set but not SLURM_ARRAY_TASK_COUNT; pass --shard-count"
                ),
            };
            [id.checked_sub(min).unwrap_or(u64::MAX), k]
        } else if let Some(index) = env("JOB_COMPLETION_INDEX") {
            let Some(k) = count else {
                bail!("--shard env with JOB_COMPLETION_INDEX (Kubernetes) needs --shard-count K");
            };
            [number("JOB_COMPLETION_INDEX", &index)?, k]
        } else {
            bail!(
                "--shard env: neither SLURM_ARRAY_TASK_ID (Slurm array job) nor JOB_COMPLETION_INDEX (Kubernetes Indexed Job) is set"
            );
        }
    } else {
        let Some((i, k)) = spec.split_once('/') else {
            bail!("--shard `{spec}`: expected I/K (for example 0/4) or env");
        };
        [number("shard index", i)?, number("shard count", k)?]
    };
    if k == 0 || i >= k {
        bail!(
            "--shard {i}/{k}: the index must be below the count (0 to {})",
            k.max(1) - 1
        );
    }
    Ok([i, k])
}

/// One unit of work: episode `index` with `method`.
#[derive(Debug, Clone, Copy)]
struct Task {
    index: u64,
    method: Method,
}

/// Runs one episode of the batch, building its record. A panic inside the simulation is an
/// `error` record (the simulation failed), not the batch's end.
fn run_task(
    base: &Scenario,
    model: &MobileManipulator,
    seed: u64,
    task: Task,
    renderer: &mut Option<Renderer>,
) -> (EpisodeRecord, Option<Scenario>) {
    let started = std::time::Instant::now();
    let drawn = base.draw_episode(model, seed, task.index);
    let (scenario, draw) = match drawn {
        Ok(d) => d,
        Err(e) => {
            return (
                error_record(base, model, seed, task, format!("{e}"), started),
                None,
            );
        }
    };
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let episode =
            Episode::with_renderer(&scenario, EpisodeOptions::new(task.method), renderer.take())?;
        let mut episode = episode;
        while !episode.is_finished() {
            episode.step()?;
        }
        Ok::<_, hvs_sim::Error>(episode.finish_with_renderer())
    }));
    let record = match run {
        Ok(Ok((result, r))) => {
            *renderer = Some(r);
            record_of(&scenario, &draw, task.method, &result, started)
        }
        Ok(Err(e)) => error_record(base, model, seed, task, format!("{e}"), started),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            error_record(
                base,
                model,
                seed,
                task,
                format!("the simulation panicked: {what}"),
                started,
            )
        }
    };
    (record, Some(scenario))
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// The record of a finished episode.
pub fn record_of(
    scenario: &Scenario,
    draw: &hvs_sim::randomize::EpisodeDraw,
    method: Method,
    r: &EpisodeResult,
    started: std::time::Instant,
) -> EpisodeRecord {
    let t = r.table1();
    let servo = r.servo_samples();
    let last = servo.last();
    let outcome = r.outcome();
    let reason = match outcome {
        hvs_sim::EpisodeOutcome::Success => None,
        hvs_sim::EpisodeOutcome::NotGrasped => Some(format!(
            "grasp pose reached, but the bottle was {}",
            if r.grasped {
                "lifted and the gripper reports it empty"
            } else {
                "not lifted with the gripper"
            }
        )),
        hvs_sim::EpisodeOutcome::BottleKnockedOver => Some(format!(
            "the bottle is tilted {:.0}°{}",
            r.bottle_tilt_rad.to_degrees(),
            if r.bottle_fell {
                " and off the table"
            } else {
                ""
            }
        )),
        hvs_sim::EpisodeOutcome::JointLimit => Some("an arm joint left its position range".into()),
        hvs_sim::EpisodeOutcome::Numerical => Some(format!(
            "a non-finite number in {} period(s)",
            r.nonfinite_periods
        )),
        _ => r.failure.clone(),
    };
    let cell_values = scenario
        .randomize
        .cell_values(draw.cell)
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect();
    EpisodeRecord {
        index: draw.index,
        method: method.name().into(),
        seed: draw.seed,
        cell: draw.cell,
        cell_values,
        redraws: draw.redraws,
        marker_in_view_at_start: draw.marker_in_view,
        params: draw.values.iter().cloned().collect(),
        start: scenario.robot.base,
        outcome: outcome.name().into(),
        reason,
        time_to_grasp_s: r.grasp_pose_secs,
        base_path_ratio: finite(t.base_path_ratio),
        gripper_path_ratio: finite(t.gripper_path_ratio),
        peak_base_speed_mps: finite(t.max_base_speed_mps),
        final_position_error_m: last.and_then(|s| finite(s.pos_error)),
        final_rotation_error_rad: last.and_then(|s| finite(s.rot_error)),
        final_pixel_rms: last.and_then(|s| finite(s.pixel_error)),
        final_true_distance_m: last.and_then(|s| finite(s.true_distance)),
        periods_without_marker: servo.iter().filter(|s| !s.marker_visible).count(),
        periods_coasted: servo.iter().filter(|s| s.coasting).count(),
        simulated_s: r.samples.last().map_or(0.0, |s| s.t),
        wall_s: started.elapsed().as_secs_f64(),
    }
}

fn error_record(
    base: &Scenario,
    model: &MobileManipulator,
    seed: u64,
    task: Task,
    message: String,
    started: std::time::Instant,
) -> EpisodeRecord {
    let draw = base.draw_episode(model, seed, task.index).ok();
    let cell = (task.index % base.randomize.cells() as u64) as usize;
    EpisodeRecord {
        index: task.index,
        method: task.method.name().into(),
        seed: hvs_sim::randomize::episode_seed(seed, task.index),
        cell,
        cell_values: base
            .randomize
            .cell_values(cell)
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .collect(),
        redraws: draw.as_ref().map_or(0, |d| d.1.redraws),
        marker_in_view_at_start: draw.as_ref().is_some_and(|d| d.1.marker_in_view),
        params: draw
            .as_ref()
            .map(|d| d.1.values.iter().cloned().collect())
            .unwrap_or_default(),
        start: draw.as_ref().map_or(base.robot.base, |d| d.0.robot.base),
        outcome: "error".into(),
        reason: Some(message),
        time_to_grasp_s: None,
        base_path_ratio: None,
        gripper_path_ratio: None,
        peak_base_speed_mps: None,
        final_position_error_m: None,
        final_rotation_error_rad: None,
        final_pixel_rms: None,
        final_true_distance_m: None,
        periods_without_marker: 0,
        periods_coasted: 0,
        simulated_s: 0.0,
        wall_s: started.elapsed().as_secs_f64(),
    }
}

/// Runs a failed episode again (it is deterministic) to keep its evidence: its frames into
/// `frames` (a directory), its Rerun recording into `rrd` (a file; only with the feature
/// `rerun`). Returns the recording's size (bytes).
fn replay_failure(
    scenario: &Scenario,
    method: Method,
    frames: Option<&Path>,
    rrd: Option<&Path>,
    renderer: &mut Option<Renderer>,
) -> anyhow::Result<Option<u64>> {
    let mut writer = match frames {
        Some(dir) => Some(FrameWriter::create(dir, true)?),
        None => None,
    };
    #[cfg(feature = "rerun")]
    let mut recorder = match rrd {
        Some(path) => {
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("cannot create {}", parent.display()))?;
            }
            let title = format!("{method} on {} (a failed batch episode)", scenario.name);
            Some(crate::rrd::RrdRecorder::create(path, true, &title)?)
        }
        None => None,
    };
    #[cfg(feature = "rerun")]
    let observer = recorder
        .as_mut()
        .map(|r| r as &mut dyn crate::run::EpisodeObserver);
    #[cfg(not(feature = "rerun"))]
    let observer = match rrd {
        Some(_) => bail!("{}", crate::RRD_FEATURE),
        None => None,
    };
    let mut episode =
        Episode::with_renderer(scenario, EpisodeOptions::new(method), renderer.take())?;
    crate::run::drive_episode(&mut episode, writer.as_mut(), observer, &mut |_| {})?;
    let (result, r) = episode.finish_with_renderer();
    *renderer = Some(r);
    #[cfg(feature = "rerun")]
    if let Some(recorder) = recorder {
        return Ok(Some(recorder.finish(&result)?.bytes));
    }
    let _ = result;
    Ok(None)
}

/// The lines `hvs batch` prints for the evidence [`replay_failure`] kept (or could not keep).
fn failure_notes(
    frames: Option<&Path>,
    rrd: Option<&Path>,
    kept: anyhow::Result<Option<u64>>,
) -> Vec<String> {
    match kept {
        Ok(bytes) => {
            let mut notes = Vec::new();
            if let Some(d) = frames {
                notes.push(format!("frames of a failed episode: {}", d.display()));
            }
            if let Some(p) = rrd {
                let mb = bytes.unwrap_or(0) as f64 / 1e6;
                notes.push(format!(
                    "recording of a failed episode: {} ({mb:.1} MB)",
                    p.display()
                ));
            }
            notes
        }
        Err(e) => {
            let what: Vec<String> = frames
                .into_iter()
                .chain(rrd)
                .map(|p| p.display().to_string())
                .collect();
            vec![format!(
                "evidence of a failed episode not saved ({}): {e:#}",
                what.join(", ")
            )]
        }
    }
}

/// Runs `hvs batch`.
pub fn run(args: &BatchArgs, out: &mut dyn Write) -> anyhow::Result<Outcome> {
    if args.runs == 0 {
        bail!("--runs must be at least 1");
    }
    if let Some(r) = args.min_success
        && !(0.0..=1.0).contains(&r)
    {
        bail!("--min-success {r}: must be 0 to 1");
    }
    if args.rrd_on_failure && !cfg!(feature = "rerun") {
        bail!("--rrd-on-failure: {}", crate::RRD_FEATURE);
    }
    let (scenario, text, scenario_file) = load_batch_scenario(args.scenario.as_deref())?;
    let shard = match &args.shard {
        Some(spec) => Some(parse_shard(spec, args.shard_count, &|v| {
            std::env::var(v).ok()
        })?),
        None => None,
    };
    let mut methods: Vec<Method> = Vec::new();
    for m in &args.methods {
        let m = Method::from(*m);
        if !methods.contains(&m) {
            methods.push(m);
        }
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join("batch"));
    if dir.exists() && !dir.is_dir() {
        bail!("{} is not a directory", dir.display());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let manifest = Manifest {
        scenario: scenario.name.clone(),
        scenario_file: scenario_file.clone(),
        scenario_fingerprint: format!("{:016x}", scenario.fingerprint()),
        scenario_toml: text,
        seed: args.seed,
        runs: args.runs,
        cells: scenario.randomize.cells(),
        methods: methods.iter().map(|m| m.name().to_owned()).collect(),
        shard: shard.unwrap_or([0, 1]),
        hvs_version: env!("CARGO_PKG_VERSION").into(),
    };
    let (manifest_name, records_name) = record::file_names(shard);
    let (manifest_path, records_path) = (dir.join(&manifest_name), dir.join(&records_name));
    if args.force {
        for f in [&manifest_path, &records_path] {
            if f.exists() {
                std::fs::remove_file(f)
                    .with_context(|| format!("cannot remove {}", f.display()))?;
            }
        }
    } else if manifest_path.exists() {
        let old = record::read_manifest(&manifest_path)?;
        if !old.same_batch(&manifest) {
            bail!(
                "{} holds a batch of another scenario or seed (`{}`, seed {}); pass another --out, or --force to start over",
                dir.display(),
                old.scenario,
                old.seed
            );
        }
    }
    let (mut records, complete) = if records_path.exists() {
        record::read_records(&records_path)?
    } else {
        (Vec::new(), 0)
    };
    let done: BTreeSet<(u64, String)> = records.iter().map(EpisodeRecord::key).collect();
    let in_shard = |k: u64| shard.is_none_or(|[i, n]| k % n == i);
    let todo: VecDeque<Task> = (0..manifest.episodes())
        .filter(|&k| in_shard(k))
        .flat_map(|index| methods.iter().map(move |&method| Task { index, method }))
        .filter(|t| !done.contains(&(t.index, t.method.name().to_owned())))
        .collect();
    record::write_atomically(
        &manifest_path,
        &format!("{}\n", serde_json::to_string_pretty(&manifest)?),
    )?;
    writeln!(
        out,
        "hvs batch: `{}`, seed {}, {} episode(s) x {} cell(s) x {} law(s){}, {} to run ({} recorded), {jobs} worker(s), writing to {}",
        manifest.scenario,
        manifest.seed,
        manifest.runs,
        manifest.cells,
        methods.len(),
        shard.map_or(String::new(), |[i, k]| format!(", shard {i}/{k}")),
        todo.len(),
        done.len(),
        dir.display()
    )?;
    let mut writer = RecordWriter::open(&records_path, complete)?;
    let model = model()?;
    let total = todo.len();
    let queue = Mutex::new(todo);
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} ETA {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix("batch");
    let (frames_dir, rrd_dir) = (dir.join("frames"), dir.join("recordings"));
    let (tx, rx) = mpsc::channel::<EpisodeRecord>();
    let evidence: Mutex<Vec<String>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| -> anyhow::Result<()> {
        for _ in 0..jobs.min(total.max(1)) {
            let tx = tx.clone();
            let (queue, scenario, model, evidence) = (&queue, &scenario, &model, &evidence);
            let (frames_dir, rrd_dir) = (&frames_dir, &rrd_dir);
            let (save_frames, save_rrd) = (args.frames_on_failure, args.rrd_on_failure);
            let seed = args.seed;
            scope.spawn(move || {
                let mut renderer: Option<Renderer> = None;
                while let Some(task) = queue.lock().ok().and_then(|mut q| q.pop_front()) {
                    let (record, drawn) = run_task(scenario, model, seed, task, &mut renderer);
                    if (save_frames || save_rrd)
                        && !record.succeeded()
                        && let Some(s) = drawn
                    {
                        let name = format!("{}-{:06}", task.method, task.index);
                        let frames = save_frames.then(|| frames_dir.join(&name));
                        let rrd = save_rrd.then(|| rrd_dir.join(format!("{name}.rrd")));
                        let kept = replay_failure(
                            &s,
                            task.method,
                            frames.as_deref(),
                            rrd.as_deref(),
                            &mut renderer,
                        );
                        let notes = failure_notes(frames.as_deref(), rrd.as_deref(), kept);
                        if let Ok(mut e) = evidence.lock() {
                            e.extend(notes);
                        }
                    }
                    if tx.send(record).is_err() {
                        break;
                    }
                }
                // The renderer releases its GPU objects one renderer at a time, process-wide.
                drop(renderer);
            });
        }
        drop(tx);
        let (mut finished, mut succeeded) = (0usize, 0usize);
        let plain = bar.is_hidden();
        let every = (total / 20).max(1);
        let started = std::time::Instant::now();
        for record in rx {
            writer.write(&record)?;
            finished += 1;
            succeeded += usize::from(record.succeeded());
            let message = format!(
                "success {:.1} % ({succeeded}/{finished})",
                100.0 * succeeded as f64 / finished as f64
            );
            if plain {
                if finished % every == 0 || finished == total {
                    let eta = started.elapsed().as_secs_f64() / finished as f64
                        * (total - finished) as f64;
                    eprintln!("batch: {finished}/{total} done, ETA {eta:.0} s, {message}");
                }
            } else {
                bar.inc(1);
                bar.set_message(message);
            }
            records.push(record);
        }
        Ok(())
    })?;
    bar.finish();
    let records = record::dedup(records)?;
    let expected = (0..manifest.episodes()).filter(|&k| in_shard(k)).count() * methods.len();
    let mine: Vec<EpisodeRecord> = records
        .into_iter()
        .filter(|r| in_shard(r.index) && manifest.methods.contains(&r.method))
        .collect();
    if mine.len() == expected {
        record::write_sorted(&records_path, &mine)?;
    }
    if let Ok(e) = evidence.lock() {
        for note in e.iter() {
            writeln!(out, "{note}")?;
        }
    }
    let rep = report::report(&manifest, &mine);
    if shard.is_none() {
        write_reports(&dir, &scenario, &manifest, &mine, &rep)?;
        writeln!(out, "wrote {} and the reports", records_path.display())?;
    } else {
        writeln!(
            out,
            "wrote {}; merge the shards with `hvs merge DIR... --out DIR`",
            records_path.display()
        )?;
    }
    summary(out, &rep, args.min_success)
}

/// Prints each method's success rate and applies `--min-success`.
pub fn summary(
    out: &mut dyn Write,
    rep: &report::Report,
    min_success: Option<f64>,
) -> anyhow::Result<Outcome> {
    let mut outcome = Outcome::Success;
    for m in &rep.methods {
        let g = &m.overall;
        let below = min_success.is_some_and(|r| g.success_rate < r);
        writeln!(
            out,
            "  {}: {}/{} succeeded ({:.1} %, 95 % interval {:.1}-{:.1} %){}",
            m.method,
            g.successes,
            g.episodes,
            100.0 * g.success_rate,
            100.0 * g.success_rate_95[0],
            100.0 * g.success_rate_95[1],
            if below { ", below --min-success" } else { "" }
        )?;
        if below {
            outcome = Outcome::Failed;
        }
    }
    Ok(outcome)
}

/// Writes `report.json`, `report.md`, `junit.xml` and the figures.
pub fn write_reports(
    dir: &Path,
    scenario: &Scenario,
    manifest: &Manifest,
    records: &[EpisodeRecord],
    rep: &report::Report,
) -> anyhow::Result<()> {
    record::write_atomically(
        &dir.join("report.json"),
        &format!("{}\n", serde_json::to_string_pretty(rep)?),
    )?;
    record::write_atomically(&dir.join("report.md"), &report::markdown(rep))?;
    record::write_atomically(&dir.join("junit.xml"), &report::junit(manifest, records))?;
    plots::starts(&dir.join("starts.png"), scenario, manifest, records)?;
    plots::time_to_grasp(&dir.join("time_to_grasp.png"), manifest, records)?;
    if manifest.cells > 1 {
        plots::cells(&dir.join("cells.png"), rep)?;
    }
    Ok(())
}
