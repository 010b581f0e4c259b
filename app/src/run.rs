//! `hvs run`: one episode of the paper's experiment on the simulator, with its log, summary,
//! figures and (optionally) the camera's frames.

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use hvs_sim::{Episode, EpisodeOptions, EpisodeResult, Method, Scenario};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Value, json};

use crate::Outcome;
use crate::cli::{LawName, RunArgs};
use crate::frames::{FrameWriter, check_new_file};
use crate::plots;
use crate::snapshot::load_scenario;

/// The files `hvs run` writes into its output directory.
pub const RUN_FILES: [&str; 7] = [
    "run.csv",
    "summary.json",
    "fig4_paths.png",
    "fig5_velocities.png",
    "fig6_distance.png",
    "fig7_image_features.png",
    "fig8_kalman.png",
];

impl From<LawName> for Method {
    fn from(law: LawName) -> Self {
        match law {
            LawName::Ibvs => Self::Ibvs,
            LawName::Pbvs => Self::Pbvs,
            LawName::Hvs => Self::Hvs,
        }
    }
}

/// Refuses to overwrite any of `files` in `dir` unless `force`; creates `dir`.
pub fn prepare_dir(dir: &Path, files: &[&str], force: bool) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("{} is not a directory", dir.display());
    }
    for f in files {
        check_new_file(&dir.join(f), force)?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// A progress bar on stderr over the episode's simulated time (when stderr is not a terminal,
/// [`run_episode`] prints a plain line every 5 simulated seconds instead).
pub fn progress_bar(scenario: &Scenario, label: &str) -> ProgressBar {
    let bar = ProgressBar::new((scenario.servo.timeout / scenario.servo.period).ceil() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>5} [{bar:30}] {pos:>4} periods {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(label.to_owned());
    bar
}

/// Watches an episode period by period (`hvs run --rrd` records it).
pub trait EpisodeObserver {
    /// Whether it needs the camera's colour frames ([`hvs_sim::SimCamera::last_rgb`]).
    fn wants_colour(&self) -> bool;
    /// Before the first period.
    fn start(&mut self, episode: &Episode) -> anyhow::Result<()>;
    /// Before each period, and once after the last: the world at its time.
    fn world(&mut self, episode: &Episode) -> anyhow::Result<()>;
    /// After each period.
    fn period(&mut self, episode: &Episode) -> anyhow::Result<()>;
}

/// Runs one episode to its end, updating `bar` and writing frames into `frames` if given.
pub fn run_episode(
    scenario: &Scenario,
    options: EpisodeOptions,
    bar: &ProgressBar,
    frames: Option<&mut FrameWriter>,
) -> anyhow::Result<EpisodeResult> {
    run_episode_observed(scenario, options, bar, frames, None)
}

/// As [`run_episode`], with `observer` watching every period.
pub fn run_episode_observed(
    scenario: &Scenario,
    options: EpisodeOptions,
    bar: &ProgressBar,
    frames: Option<&mut FrameWriter>,
    observer: Option<&mut dyn EpisodeObserver>,
) -> anyhow::Result<EpisodeResult> {
    let mut episode = Episode::new(scenario, options)?;
    drive_episode(&mut episode, frames, observer, &mut |episode| {
        let n = episode.samples().len();
        if let Some(s) = episode.samples().last() {
            let message = format!(
                "t {:5.1} s  {:<9}  {:.3} m to go",
                s.t,
                s.phase.name(),
                s.true_distance
            );
            if bar.is_hidden() {
                // Not a terminal (CI, a log file): a plain line every 5 s of simulated time.
                if n % 50 == 1 {
                    eprintln!("{:>5}: {message}", options.method);
                }
            } else {
                bar.set_position(n as u64);
                bar.set_message(message);
            }
        }
    })?;
    bar.finish();
    Ok(episode.finish())
}

/// Steps `episode` to its end: `observer` sees it before and after every period and at the
/// end, `frames` gets every rendered frame (colour frames are kept for either), `progress` is
/// called after every period.
pub fn drive_episode(
    episode: &mut Episode,
    mut frames: Option<&mut FrameWriter>,
    mut observer: Option<&mut dyn EpisodeObserver>,
    progress: &mut dyn FnMut(&Episode),
) -> anyhow::Result<()> {
    let colour = frames.is_some() || observer.as_ref().is_some_and(|o| o.wants_colour());
    episode.camera_mut().keep_colour(colour);
    if let Some(o) = observer.as_deref_mut() {
        o.start(episode)?;
    }
    while !episode.is_finished() {
        if let Some(o) = observer.as_deref_mut() {
            o.world(episode)?;
        }
        let rendered = episode.step()?;
        if let Some(o) = observer.as_deref_mut() {
            o.period(episode)?;
        }
        progress(episode);
        let n = episode.samples().len();
        if let (Some(writer), true, Some(s)) =
            (frames.as_deref_mut(), rendered, episode.samples().last())
            && let Some(rgb) = episode.camera().last_rgb()
        {
            writer.write(n - 1, s.t, rgb)?;
        }
    }
    if let Some(o) = observer {
        o.world(episode)?;
    }
    Ok(())
}

/// Whether an episode did what it is for: the grasp pose reached and the bottle held.
pub fn succeeded(r: &EpisodeResult) -> bool {
    r.converged && r.grasped && r.gripper_holding
}

/// Runs `hvs run`.
pub fn run(args: &RunArgs, out: &mut dyn Write) -> anyhow::Result<Outcome> {
    let mut scenario = load_scenario(args.scenario.as_deref())?;
    if let Some(k) = args.episode {
        let (drawn, draw) = scenario.draw_episode(&crate::batch::model()?, args.seed, k)?;
        let values: Vec<String> = draw
            .values
            .iter()
            .map(|(name, v)| format!("{name} = {v}"))
            .collect();
        writeln!(
            out,
            "episode {k} of the batch with seed {}: stream seed {}, grid cell {}, {} redraw(s){}",
            args.seed,
            draw.seed,
            draw.cell,
            draw.redraws,
            if values.is_empty() {
                String::new()
            } else {
                format!("; {}", values.join(", "))
            }
        )?;
        scenario = drawn;
    }
    let method = Method::from(args.method);
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(method.name()));
    if let Some(rrd) = &args.rrd {
        if !cfg!(feature = "rerun") {
            anyhow::bail!("--rrd: {}", crate::RRD_FEATURE);
        }
        check_new_file(rrd, args.force)?;
    }
    prepare_dir(&dir, &RUN_FILES, args.force)?;
    let mut frames = match &args.frames {
        Some(d) => Some(FrameWriter::create(d, args.force)?),
        None => None,
    };
    let options = EpisodeOptions {
        method,
        kalman: !args.no_kalman,
    };
    writeln!(
        out,
        "hvs run: {method} on scenario `{}`{}, writing to {}",
        scenario.name,
        if args.no_kalman {
            " without the Kalman filter"
        } else {
            ""
        },
        dir.display()
    )?;
    let bar = progress_bar(&scenario, method.name());
    #[cfg(feature = "rerun")]
    let mut recorder = match &args.rrd {
        Some(path) => {
            let title = format!("{method} on {}", scenario.name);
            Some(crate::rrd::RrdRecorder::create(path, args.force, &title)?)
        }
        None => None,
    };
    #[cfg(feature = "rerun")]
    let observer = recorder.as_mut().map(|r| r as &mut dyn EpisodeObserver);
    #[cfg(not(feature = "rerun"))]
    let observer = None;
    let result = run_episode_observed(&scenario, options, &bar, frames.as_mut(), observer)?;
    write_outputs(&dir, &scenario, &result, options)?;
    write_result(out, &result, &dir, frames.as_ref())?;
    #[cfg(feature = "rerun")]
    if let Some(recorder) = recorder {
        writeln!(out, "  {}", recorder.finish(&result)?)?;
    }
    Ok(if succeeded(&result) {
        Outcome::Success
    } else {
        Outcome::Failed
    })
}

fn write_result(
    out: &mut dyn Write,
    r: &EpisodeResult,
    dir: &Path,
    frames: Option<&FrameWriter>,
) -> anyhow::Result<()> {
    let t = r.table1();
    match (r.converged, &r.failure) {
        (true, _) => writeln!(
            out,
            "{}: grasp pose reached after {:.1} s ({} periods); bottle {}",
            r.method,
            t.time_s.unwrap_or(f64::NAN),
            r.iterations,
            if r.grasped { "grasped" } else { "NOT grasped" }
        )?,
        (false, Some(why)) => writeln!(out, "{}: did not converge: {why}", r.method)?,
        (false, None) => writeln!(out, "{}: did not converge", r.method)?,
    }
    writeln!(
        out,
        "  base path {:.2} m (ratio {:.3}), gripper path {:.2} m (ratio {:.3}), peak base speed {:.2} m/s",
        t.base_distance_m,
        t.base_path_ratio,
        t.gripper_distance_m,
        t.gripper_path_ratio,
        t.max_base_speed_mps
    )?;
    let w = &r.timing;
    writeln!(
        out,
        "  wall {:.1} s: physics {:.1}, render {:.1}, detect {:.1}, pose {:.2}, control {:.2}",
        r.wall_secs, w.physics, w.render, w.detect, w.pose, w.control
    )?;
    let frames = frames.map_or(String::new(), |f| format!("; {} frames", f.written()));
    writeln!(
        out,
        "  wrote {}, summary.json and 5 figures{frames}",
        dir.join("run.csv").display()
    )?;
    Ok(())
}

/// `summary.json` of one episode.
pub fn summary(scenario: &Scenario, r: &EpisodeResult, options: EpisodeOptions) -> Value {
    let t = r.table1();
    let last = r.servo_samples().last();
    let mut v = json!({
        "scenario": scenario.name,
        "method": r.method.name(),
        "kalman": options.kalman,
        "converged": r.converged,
        "grasped": r.grasped,
        "gripper_holding": r.gripper_holding,
        "iterations": r.iterations,
        "pre_grasp_time_s": r.pre_grasp_secs,
        "final_true_position_error_m": last.map(|s| s.true_distance),
        "failure": r.failure,
        "simulated_s": r.samples.last().map(|s| s.t),
        "periods_coasted": r.servo_samples().iter().filter(|s| s.coasting).count(),
        "periods_without_marker": r.servo_samples().iter().filter(|s| !s.marker_visible).count(),
        "kalman_filter": r.filter_stats(),
        "tracker_searches": tracker_searches(r),
        "stalled_at_s": r.samples.iter().filter(|s| s.stalled).map(|s| s.t).collect::<Vec<_>>(),
        "timing_s": {
            "physics": r.timing.physics,
            "render": r.timing.render,
            "detect": r.timing.detect,
            "pose": r.timing.pose,
            "control": r.timing.control,
            "total": r.timing.total(),
            "wall": r.wall_secs,
        },
    });
    if let (Value::Object(map), Ok(Value::Object(table))) = (&mut v, serde_json::to_value(t)) {
        map.extend(table);
    }
    v
}

/// How often the marker tracker found the marker from its prediction, in its region of
/// interest, in the whole frame after the region failed, or searched only the whole frame.
pub fn tracker_searches(r: &EpisodeResult) -> Value {
    use hvs_control::vision::Search;
    let mut counts = [0usize; 4];
    for s in &r.samples {
        match s.search {
            Some(Search::Prediction) => counts[0] += 1,
            Some(Search::Region(_)) => counts[1] += 1,
            Some(Search::FullFrameAfterRegion(_)) => counts[2] += 1,
            Some(Search::FullFrame) => counts[3] += 1,
            None => {}
        }
    }
    json!({
        "prediction": counts[0],
        "region": counts[1],
        "full_frame_after_region": counts[2],
        "full_frame": counts[3],
    })
}

fn csv_number(out: &mut String, x: f64) {
    if x.is_finite() {
        let _ = write!(out, ",{x}");
    } else {
        out.push(',');
    }
}

/// `run.csv`: one row per control period.
pub fn csv(r: &EpisodeResult) -> String {
    let mut s = String::from(
        "t,phase,base_x,base_y,base_alpha,gripper_x,gripper_y,gripper_z,\
         est_gripper_x,est_gripper_y,est_gripper_z,raw_gripper_x,raw_gripper_y,raw_gripper_z,\
         cmd_q1,cmd_q2,cmd_q3,cmd_q4,cmd_q5,cmd_q6,cmd_omega,cmd_v,\
         u1,v1,u2,v2,u3,v3,u4,v4,ud1,vd1,ud2,vd2,ud3,vd3,ud4,vd4,\
         pos_error,rot_error,pixel_error,marker_visible,true_distance,lyapunov,base_speed,\
         coasting,frame_age\n",
    );
    for x in &r.samples {
        let _ = write!(s, "{},{}", x.t, x.phase.name());
        for v in [x.base.x, x.base.y, x.base.alpha] {
            csv_number(&mut s, v);
        }
        for p in [Some(x.gripper), x.estimated_gripper, x.raw_gripper] {
            for i in 0..3 {
                csv_number(&mut s, p.map_or(f64::NAN, |p| p.translation.vector[i]));
            }
        }
        for v in x.command.iter() {
            csv_number(&mut s, *v);
        }
        for i in 0..4 {
            let p = x.points.map(|p| p[i]);
            csv_number(&mut s, p.map_or(f64::NAN, |p| p.x));
            csv_number(&mut s, p.map_or(f64::NAN, |p| p.y));
        }
        for d in &x.desired {
            csv_number(&mut s, d.x);
            csv_number(&mut s, d.y);
        }
        for v in [x.pos_error, x.rot_error, x.pixel_error] {
            csv_number(&mut s, v);
        }
        let _ = write!(s, ",{}", u8::from(x.marker_visible));
        for v in [x.true_distance, x.lyapunov, x.base_speed] {
            csv_number(&mut s, v);
        }
        let _ = write!(s, ",{}", u8::from(x.coasting));
        // A difference of two exact clock readings, shown to the microsecond.
        csv_number(
            &mut s,
            x.frame_age.map_or(f64::NAN, |a| (a * 1e6).round() / 1e6),
        );
        s.push('\n');
    }
    s
}

fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `run.csv`, `summary.json` and the five figures into `dir`.
pub fn write_outputs(
    dir: &Path,
    scenario: &Scenario,
    r: &EpisodeResult,
    options: EpisodeOptions,
) -> anyhow::Result<()> {
    write_outputs_with(dir, scenario, r, options, serde_json::Map::new())
}

/// As [`write_outputs`], with `extra` keys added to `summary.json`.
pub fn write_outputs_with(
    dir: &Path,
    scenario: &Scenario,
    r: &EpisodeResult,
    options: EpisodeOptions,
    extra: serde_json::Map<String, Value>,
) -> anyhow::Result<()> {
    write_file(&dir.join("run.csv"), &csv(r))?;
    let mut summary = summary(scenario, r, options);
    if let Value::Object(map) = &mut summary {
        map.extend(extra);
    }
    write_file(
        &dir.join("summary.json"),
        &format!("{}\n", serde_json::to_string_pretty(&summary)?),
    )?;
    plots::paths(&dir.join("fig4_paths.png"), scenario, &[r])?;
    plots::velocities(&dir.join("fig5_velocities.png"), r)?;
    plots::distance(&dir.join("fig6_distance.png"), &[r])?;
    let size = (scenario.camera.size[0], scenario.camera.size[1]);
    plots::image_features(&dir.join("fig7_image_features.png"), r, size)?;
    plots::kalman(&dir.join("fig8_kalman.png"), r)?;
    Ok(())
}
