//! Render + readback of the eye-in-hand camera's 1280x720 frame, on whatever adapter wgpu picks
//! (Mesa's llvmpipe on CPU-only machines; `WGPU_BACKEND=vulkan` or `gl` to choose).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use hvs_sim::render::{Renderer, SceneGeometry};
use hvs_sim::{Scenario, SimWorld};

fn bench(c: &mut Criterion) {
    let world = SimWorld::new(&Scenario::default()).unwrap();
    let geometry = SceneGeometry::new(&world);
    let mut renderer = Renderer::new(1280, 720).unwrap();
    eprintln!("adapter: {}", renderer.adapter());
    let mut scratch = Vec::new();
    c.bench_function("render_readback_1280x720_start_view", |b| {
        b.iter(|| {
            world
                .render_camera(&geometry, &mut renderer, &mut scratch)
                .unwrap()
        });
    });
    let mut goal = Scenario::default();
    goal.robot.base = [0.0, -1.15, std::f64::consts::FRAC_PI_2];
    let world = SimWorld::new(&goal).unwrap();
    c.bench_function("render_readback_1280x720_goal_view", |b| {
        b.iter(|| {
            world
                .render_camera(&geometry, &mut renderer, &mut scratch)
                .unwrap()
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
