//! Render + readback of the eye-in-hand camera's 1280x720 frame, on whatever adapter wgpu picks
//! (Mesa's llvmpipe on CPU-only machines; `WGPU_BACKEND=vulkan` or `gl` to choose): the grey
//! image the servo loop reads, and grey plus colour (what saving frames costs), at the paper's
//! start view (marker 2.2 m away) and at the grasp pose (the board fills the upper frame).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use hvs_sim::render::{Readback, Renderer, SceneGeometry};
use hvs_sim::{Scenario, SimWorld};

fn bench(c: &mut Criterion) {
    let start = Scenario::default();
    let mut goal = Scenario::default();
    goal.robot.base = goal.goal.base;
    goal.robot.joints = goal.goal.joints;
    let mut renderer = Renderer::new(1280, 720).unwrap();
    eprintln!("adapter: {}", renderer.adapter());
    let mut scratch = Vec::new();
    for (view, scenario) in [("start_view", &start), ("close_view", &goal)] {
        let world = SimWorld::new(scenario).unwrap();
        let geometry = SceneGeometry::new(&world);
        let camera = world.true_world_from_camera().unwrap();
        let k = scenario.intrinsics();
        for (what, readback) in [
            ("grey", Readback::Grey),
            ("grey_and_colour", Readback::GreyAndColour),
        ] {
            c.bench_function(&format!("render_1280x720_{view}_{what}"), |b| {
                b.iter(|| {
                    world
                        .render_view_frame(
                            &geometry,
                            &mut renderer,
                            &camera,
                            &k,
                            &mut scratch,
                            readback,
                        )
                        .unwrap()
                });
            });
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
