//! `hvs servo-camera`: a free-flying camera servoed on four points.

use std::io::Write;

use anyhow::bail;
use hvs_control::free_camera::FreeCameraServo;
use hvs_control::gain::{AdaptiveGain, Gain};
use hvs_control::ibvs::Ibvs;
use hvs_control::interaction::InteractionMatrixMode;
use hvs_control::law::ServoLaw;
use hvs_control::pbvs::Pbvs;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::json;

use crate::cli::{InteractionName, NumberList, ServoCameraArgs};
use hvs_control::law::Law;

fn pose(name: &str, v: &NumberList) -> anyhow::Result<Isometry3<f64>> {
    let &[tx, ty, tz, ux, uy, uz] = v.0.as_slice() else {
        bail!(
            "--{name} needs 6 comma-separated values TX,TY,TZ,TUX,TUY,TUZ, got {}: {:?}",
            v.0.len(),
            v.0
        );
    };
    Ok(Isometry3::from_parts(
        Translation3::new(tx, ty, tz),
        UnitQuaternion::from_scaled_axis(Vector3::new(ux, uy, uz)),
    ))
}

/// Runs `hvs servo-camera`.
pub fn run(args: &ServoCameraArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let (start, goal) = (pose("start", &args.start)?, pose("goal", &args.goal)?);
    for (name, v) in [
        ("square", args.square),
        ("dt", args.dt),
        ("stop", args.stop),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("--{name} must be a positive number, got {v}");
        }
    }
    for (name, p) in [("start", &start), ("goal", &goal)] {
        if p.translation.z <= args.square {
            bail!(
                "--{name}: the points must be in front of the camera (TZ = {} m is too close for a {} m square)",
                p.translation.z,
                args.square
            );
        }
    }
    let gain = match &args.adaptive {
        Some(a) => {
            let &[l0, linf, slope] = a.0.as_slice() else {
                bail!(
                    "--adaptive needs 3 comma-separated values L0,LINF,SLOPE, got {:?}",
                    a.0
                );
            };
            Gain::Adaptive(AdaptiveGain::new(l0, linf, slope)?)
        }
        None => Gain::constant(args.gain)?,
    };
    let kappa = match args.kappa {
        Some(k) => Gain::constant(k)?,
        None => gain,
    };
    let interaction = match args.interaction {
        InteractionName::Current => InteractionMatrixMode::Current,
        InteractionName::Desired => InteractionMatrixMode::Desired,
        InteractionName::Mean => InteractionMatrixMode::Mean,
    };
    let ibvs = Ibvs {
        gain,
        interaction,
        ..Ibvs::default()
    };
    let pbvs = Pbvs {
        gain: kappa,
        ..Pbvs::default()
    };
    let law = match args.law {
        Law::Ibvs => ServoLaw::Ibvs(ibvs),
        Law::Pbvs => ServoLaw::Pbvs(pbvs),
        Law::Hvs => ServoLaw::Hybrid { pbvs, ibvs },
    };
    let servo = FreeCameraServo {
        law,
        square_side: args.square,
        dt_secs: args.dt,
        stop_e2: args.stop,
        max_iterations: args.max_iter,
    };
    let result = servo.run(&start, &goal);
    if args.json {
        let trajectory: Vec<_> = result
            .trajectory
            .iter()
            .map(|s| {
                let m = s.camera_from_object.to_homogeneous();
                json!({
                    "v": s.camera_twist.as_slice(),
                    "s": s.features,
                    "camera_from_object": (0..4).map(|r| (0..4).map(|c| m[(r, c)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
                })
            })
            .collect();
        let value = json!({"iterations": result.iterations, "converged": result.converged, "trajectory": trajectory});
        writeln!(out, "{}", serde_json::to_string(&value)?)?;
        return Ok(());
    }
    let last = result.trajectory.last().map(|s| s.e2).unwrap_or(f64::NAN);
    let t = result
        .trajectory
        .last()
        .map(|s| s.camera_from_object.translation.vector)
        .unwrap_or_default();
    writeln!(
        out,
        "{:?}: {} after {} iterations ({:.2} s), final |e|^2 = {last:.3e}, camera at ({:.4}, {:.4}, {:.4}) m",
        args.law,
        if result.converged {
            "converged"
        } else {
            "NOT converged"
        },
        result.iterations,
        result.iterations as f64 * args.dt,
        t.x,
        t.y,
        t.z
    )?;
    Ok(())
}
