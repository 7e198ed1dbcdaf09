//! FK + Jacobian of the PRBT's rig frame, per call.
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use stereo_servo::robot::urdf;

fn bench(c: &mut Criterion) {
    let prbt = urdf::prbt();
    let rig = prbt.link_index("rig").unwrap();
    let q = [0.3, -0.4, 0.9, 0.2, -0.7, 1.1];
    c.bench_function("prbt fk rig", |b| b.iter(|| prbt.forward_index(black_box(&q), rig)));
    c.bench_function("prbt fk + jacobian rig", |b| b.iter(|| prbt.jacobian_root_index(black_box(&q), rig)));
}

criterion_group!(benches, bench);
criterion_main!(benches);
