//! `hvs snapshot`: the camera's view of a scenario's initial state, and what it should show.

use std::io::Write;

use anyhow::Context;
use hvs_control::vision::MarkerModel;
use hvs_sim::render::{Lens, SceneGeometry};
use hvs_sim::{Scenario, SimWorld};
use nalgebra::Point3;
use serde_json::json;

use crate::cli::SnapshotArgs;
use crate::frames::check_new_file;

/// Loads the scenario named on the command line, or the embedded paper scenario.
pub fn load_scenario(path: Option<&std::path::Path>) -> anyhow::Result<Scenario> {
    Ok(match path {
        Some(p) => Scenario::from_file(p)?,
        None => Scenario::default(),
    })
}

/// Runs `hvs snapshot`.
pub fn run(args: &SnapshotArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let scenario = load_scenario(args.scenario.as_deref())?;
    let json_path = args.out.with_extension("json");
    check_new_file(&args.out, args.force)?;
    check_new_file(&json_path, args.force)?;
    let world = SimWorld::new(&scenario)?;
    let geometry = SceneGeometry::new(&world);
    let k = scenario.intrinsics();
    // Through the scenario's lens, if it distorts: a pinhole canvas remapped.
    let distortion = scenario.distortion();
    let lens = match &distortion {
        Some(d) => Some(Lens::new(&k, d).context("the lens model does not invert over the image")?),
        None => None,
    };
    let canvas = lens.as_ref().map_or(k, |l| l.canvas);
    let mut renderer = scenario.renderer_of_size(canvas.width, canvas.height)?;
    let camera = world
        .true_world_from_camera()
        .context("the robot has no camera link")?;
    let image = world.render_view(&geometry, &mut renderer, &camera, &canvas, &mut Vec::new())?;
    let image = match &lens {
        Some(l) => l.remap_rgb(&image),
        None => image,
    };
    image
        .save(&args.out)
        .with_context(|| format!("cannot write {}", args.out.display()))?;

    let world_from_camera = world
        .true_world_from_camera()
        .context("the robot has no camera link")?;
    let camera_from_marker = world_from_camera.inverse() * scenario.true_world_from_marker();
    let marker = MarkerModel::default();
    let project = |x: f64, y: f64| {
        let p = camera_from_marker * Point3::new(x, y, 0.0);
        let px = k.project(&p);
        let px = distortion.map_or(px, |d| d.distort_pixel(&k, &px));
        vec![px.x, px.y]
    };
    let m = camera_from_marker.to_homogeneous();
    let sidecar = json!({
        "image": args.out.display().to_string(),
        "scenario": scenario.name,
        "adapter": renderer.adapter(),
        "width": k.width,
        "height": k.height,
        "intrinsics_fx_fy_cx_cy": [k.fx, k.fy, k.cx, k.cy],
        "distortion_k1_k2_p1_p2_k3": distortion.map(|d| d.coefficients()),
        "camera_from_marker": (0..4).map(|r| (0..4).map(|c| m[(r, c)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "points": marker.centres.iter().map(|c| project(c.x, c.y)).collect::<Vec<_>>(),
        "corners": (0..4).flat_map(|s| marker.square_corners(s)).map(|c| project(c.x, c.y)).collect::<Vec<_>>(),
    });
    std::fs::write(&json_path, serde_json::to_string_pretty(&sidecar)?)
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    writeln!(
        out,
        "wrote {} and {} ({}x{}, {})",
        args.out.display(),
        json_path.display(),
        k.width,
        k.height,
        renderer.adapter()
    )?;
    Ok(())
}
