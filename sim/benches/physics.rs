//! Wall time of one 1 kHz physics step of the whole scene: base, wheels, arm, gripper, ground,
//! marker board, table, bottle.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use hvs_control::kinematics::Command;
use hvs_control::robot::Robot;
use hvs_sim::{Scenario, SimWorld};

fn bench(c: &mut Criterion) {
    let mut world = SimWorld::new(&Scenario::default()).unwrap();
    let mut cmd = Command::zeros();
    cmd[0] = 0.1;
    cmd[7] = 0.3;
    world.command(&cmd).unwrap();
    world.step_for(0.5);
    c.bench_function("physics_step_1khz_whole_scene", |b| b.iter(|| world.step()));
}

criterion_group!(benches, bench);
criterion_main!(benches);
