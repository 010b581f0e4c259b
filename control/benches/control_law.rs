//! One full control-law evaluation: FK, 6x8 Jacobian, pseudo-inverse, L_i of four points,
//! L_p, H, the HVS law and one Kalman predict + correct.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
fn bench(_c: &mut Criterion) {}
criterion_group!(benches, bench);
criterion_main!(benches);
