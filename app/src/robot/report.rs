//! The `hvs robot` command: set-up, progress, and the files it writes (those of `hvs run`,
//! `summary.json` with the run's stop, latency and tracking, and `commands.csv`).

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use hvs_sim::EpisodeOptions;
use serde_json::{Value, json};

use super::{RobotRun, RobotSession, SessionOptions, StopKind};
use crate::Outcome;
use crate::cli::RobotArgs;
use crate::frames::FrameWriter;
use crate::run::{RUN_FILES, prepare_dir, progress_bar, write_outputs_with};

/// The files `hvs robot` writes into its output directory.
pub const ROBOT_FILES: [&str; 8] = [
    RUN_FILES[0],
    RUN_FILES[1],
    RUN_FILES[2],
    RUN_FILES[3],
    RUN_FILES[4],
    RUN_FILES[5],
    RUN_FILES[6],
    "commands.csv",
];

/// Median, 95th percentile and maximum of `values` (`None` when empty).
fn spread(values: impl Iterator<Item = f64>) -> Value {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return Value::Null;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    json!({ "count": v.len(), "median": at(0.5), "p95": at(0.95), "max": at(1.0) })
}

/// The robot's part of `summary.json`.
pub fn robot_summary(run: &RobotRun) -> Value {
    json!({
        "dry_run": run.dry_run,
        "max_speed_scale": run.speed_scale,
        "controller": run.controller,
        "start_joints_rad": run.start_q,
        "stop": run.stop,
        "latency_ms": {
            "frame_to_command": spread(run.periods.iter().filter_map(|p| p.frame_to_command_ms)),
            "command_to_controller": spread(
                run.periods.iter().filter_map(|p| p.command_to_controller_ms)
            ),
        },
        "arm_tracking": run.tracking,
        "commands_sent": run.periods.iter().filter(|p| p.sequence.is_some()).count(),
        "truth": if run.ros2_base {
            "the simulated camera and scene; the arm's from the UR's encoders and the base's \
             from the ROS 2 odometry, mirrored"
        } else {
            "the simulated base, camera and scene; the arm's from the UR's encoders, mirrored"
        },
    })
}

/// `commands.csv`: one row per period.
pub fn commands_csv(run: &RobotRun) -> String {
    let mut s = String::from(
        "t,sent_at,dry_run,qd1,qd2,qd3,qd4,qd5,qd6,v,omega,sequence,frame_age,\
         frame_to_command_ms,command_to_controller_ms\n",
    );
    let cell = |s: &mut String, x: Option<f64>| {
        s.push(',');
        if let Some(x) = x.filter(|x| x.is_finite()) {
            let _ = write!(s, "{x}");
        }
    };
    for p in &run.periods {
        let _ = write!(s, "{}", p.t_s);
        cell(&mut s, p.sent_s);
        let _ = write!(s, ",{}", u8::from(run.dry_run));
        for j in 0..hvs_control::kinematics::ARM_DOF {
            cell(&mut s, p.qd.map(|q| q[j]));
        }
        cell(&mut s, p.base.map(|b| b.0));
        cell(&mut s, p.base.map(|b| b.1));
        cell(&mut s, p.sequence.map(f64::from));
        cell(&mut s, p.frame_age_s);
        cell(&mut s, p.frame_to_command_ms);
        cell(&mut s, p.command_to_controller_ms);
        s.push('\n');
    }
    s
}

/// Writes every file of a run into `dir`.
pub fn write_run(
    dir: &Path,
    session_scenario: &hvs_sim::Scenario,
    run: &RobotRun,
) -> anyhow::Result<()> {
    let options = EpisodeOptions::new(run.result.method);
    let mut extra = serde_json::Map::new();
    extra.insert("robot".into(), robot_summary(run));
    write_outputs_with(dir, session_scenario, &run.result, options, extra)?;
    let path = dir.join("commands.csv");
    std::fs::write(&path, commands_csv(run))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Runs `hvs robot`.
pub fn run(args: &RobotArgs, out: &mut dyn Write) -> anyhow::Result<Outcome> {
    let loaded = super::config::load(&args.config, args.method)?;
    let speed_scale = args
        .max_speed_scale
        .unwrap_or(loaded.config.safety.max_speed_scale);
    if !(speed_scale.is_finite() && speed_scale > 0.0 && speed_scale <= 1.0) {
        anyhow::bail!("--max-speed-scale {speed_scale}: must be in (0, 1]");
    }
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        anyhow::bail!("--duration {d}: must be a positive number of seconds");
    }
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/robot"));
    if let Some(rrd) = &args.rrd {
        if !cfg!(feature = "rerun") {
            anyhow::bail!("--rrd: {}", crate::RRD_FEATURE);
        }
        crate::frames::check_new_file(rrd, args.force)?;
    }
    prepare_dir(&dir, &ROBOT_FILES, args.force)?;
    let mut frames = match &args.frames {
        Some(d) => Some(FrameWriter::create(d, args.force)?),
        None => None,
    };
    let interrupt = super::interrupt_flag()?;
    let arm = &loaded.config.arm;
    writeln!(
        out,
        "hvs robot: {} on the UR at {}:{}{}, speed limits x{speed_scale}, writing to {}",
        loaded.method,
        arm.ur,
        arm.rtde_port,
        if args.dry_run {
            " (dry run: no command is sent)"
        } else {
            ""
        },
        dir.display()
    )?;
    let options = SessionOptions {
        method: loaded.method,
        dry_run: args.dry_run,
        speed_scale,
        duration_s: args.duration,
        keep_colour: frames.is_some() || args.rrd.is_some(),
    };
    let session = RobotSession::connect(&loaded, options, interrupt)?;
    #[cfg(feature = "rerun")]
    let mut recorder = match &args.rrd {
        Some(path) => {
            let title = format!("{} on the UR at {}", loaded.method, arm.ur);
            let mut r = crate::rrd::RrdRecorder::create(path, args.force, &title)?;
            r.start(session.world())?;
            Some(r)
        }
        None => None,
    };
    #[cfg(feature = "rerun")]
    let mut rrd_error: Option<anyhow::Error> = None;
    let q = session.start_q();
    writeln!(
        out,
        "  controller {}, joints [{}] rad; Ctrl-C stops the robot",
        session.controller(),
        q.map(|x| format!("{x:.4}")).join(", ")
    )?;
    out.flush()?;
    let scenario = session.scenario().clone();
    let bar = progress_bar(&scenario, "robot");
    let mut frame_error = None;
    let run = session.run(&mut |view| {
        let s = view.sample;
        let message = format!("t {:5.1} s  {:<9}", s.t, s.phase.name());
        if bar.is_hidden() {
            if view.index % 50 == 0 {
                eprintln!("robot: {message}");
            }
        } else {
            bar.set_position(view.index as u64 + 1);
            bar.set_message(message);
        }
        if let Some(writer) = frames.as_mut()
            && frame_error.is_none()
            && let Err(e) = save_frame(writer, view)
        {
            frame_error = Some(e);
        }
        #[cfg(feature = "rerun")]
        if let Some(r) = recorder.as_mut()
            && rrd_error.is_none()
            && let Err(e) = record_period(r, view)
        {
            rrd_error = Some(e);
        }
    });
    bar.finish_and_clear();
    write_run(&dir, &scenario, &run)?;
    let stop = &run.stop;
    let ok = if run.dry_run {
        stop.kind.is_clean()
    } else {
        stop.kind == StopKind::Finished && crate::run::succeeded(&run.result)
    };
    #[cfg(feature = "rerun")]
    let recorded = match recorder {
        Some(r) => {
            let outcome = format!("stopped at {:.2} s: {}", stop.t_s, stop.reason);
            Some(r.finish_with(&outcome, ok, Some(stop.t_s)))
        }
        None => None,
    };
    writeln!(
        out,
        "stopped at {:.2} s: {} ({:?}); arm and base commanded to zero {:.2} ms after",
        stop.t_s, stop.reason, stop.kind, stop.detect_to_zero_ms
    )?;
    let r = &run.result;
    if r.converged {
        writeln!(
            out,
            "  grasp pose reached after {:.1} s; bottle {}",
            r.grasp_pose_secs.unwrap_or(f64::NAN),
            if r.grasped && r.gripper_holding {
                "grasped"
            } else {
                "NOT grasped"
            }
        )?;
    }
    let summary = robot_summary(&run);
    let median = |key: &str| summary["latency_ms"][key]["median"].as_f64();
    writeln!(
        out,
        "  latency: frame to command {} ms, command to controller {} ms (medians); arm speed \
         tracking RMS {:.4} rad/s; {} overrun period(s)",
        median("frame_to_command").map_or("-".into(), |x| format!("{x:.1}")),
        median("command_to_controller").map_or("-".into(), |x| format!("{x:.1}")),
        run.tracking.speed_error_rms,
        run.tracking.overruns
    )?;
    writeln!(
        out,
        "  wrote {}, summary.json, commands.csv and 5 figures{}",
        dir.join("run.csv").display(),
        frames
            .as_ref()
            .map_or(String::new(), |f| format!("; {} frames", f.written()))
    )?;
    #[cfg(feature = "rerun")]
    if let Some(recorded) = recorded {
        // Closing the file fails first, else a period that could not be recorded.
        let r = recorded
            .and_then(|r| rrd_error.map_or(Ok(r), Err))
            .context("recording the run")?;
        writeln!(out, "  {r}")?;
    }
    if let Some(e) = frame_error {
        return Err(e.context("saving the camera frames"));
    }
    Ok(if ok {
        Outcome::Success
    } else {
        Outcome::Failed
    })
}

/// Records one period of `hvs robot`: the local world, the sample, the simulator's frame when
/// one was exposed or the frame the loop took from another camera.
#[cfg(feature = "rerun")]
fn record_period(
    r: &mut crate::rrd::RrdRecorder,
    view: &super::PeriodView<'_>,
) -> anyhow::Result<()> {
    r.record_world(view.world)?;
    r.record_sample(view.sample)?;
    if view.exposed
        && let Some(rgb) = view.rgb
    {
        r.record_rgb(rgb, view.sample.t)?;
    }
    if let Some(frame) = view.taken {
        r.record_grey(&frame.image, frame.stamp_secs)?;
    }
    Ok(())
}

/// Saves the period's frame: the simulator's colour frame when one was exposed, else the frame
/// the loop took from the camera (grey, stamped with its exposure time).
fn save_frame(writer: &mut FrameWriter, view: &super::PeriodView<'_>) -> anyhow::Result<()> {
    if let (true, Some(rgb)) = (view.exposed, view.rgb) {
        writer.write(view.index, view.sample.t, rgb)?;
    } else if let Some(frame) = view.taken {
        writer.write_grey(view.index, frame.stamp_secs, &frame.image)?;
    }
    Ok(())
}
