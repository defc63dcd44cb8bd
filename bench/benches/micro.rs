//! Micro-benchmarks under criterion (`just bench-micro`): inverse kinematics of the simulated
//! Panda, the planner's interpreter on a typical program, and the static gesture model's
//! inference through ONNX Runtime (skipped, with a line saying why, where the runtime or the
//! model is missing).
#![allow(missing_docs, clippy::disallowed_methods)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use deixis_panda::ik::{solve, IkOptions};
use deixis_panda::kinematics::READY;

fn ik(c: &mut Criterion) {
    let targets = deixis_bench::panda::reachable_targets(256, 42);
    let opts = IkOptions::default();
    let mut i = 0;
    c.bench_function("ik_solve_from_ready", |b| {
        b.iter(|| {
            i = (i + 1) % targets.len();
            black_box(solve(&targets[i], &READY, &opts))
        });
    });
}

fn interpreter(c: &mut Criterion) {
    c.bench_function("interpreter_give_me_that_tool", |b| {
        b.iter(|| {
            black_box(deixis_planner::lang::run(
                deixis_bench::planner::PROGRAM,
                &mut deixis_bench::planner::Free,
                deixis_planner::lang::Limits::default(),
            ))
        });
    });
}

fn gesture(c: &mut Criterion) {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/gesture_static.onnx");
    let mut classifier = match deixis_grounding::learned::OnnxClassifier::load(model.as_ref()) {
        Ok(classifier) => classifier,
        Err(e) => {
            eprintln!("gesture_static_onnx skipped: {e}");
            return;
        }
    };
    let features = [[0.1_f32; deixis_grounding::gesture::MODEL_FEATURES]];
    c.bench_function("gesture_static_onnx", |b| {
        b.iter(|| black_box(classifier.classify_features(&features)));
    });
}

criterion_group!(micro, ik, interpreter, gesture);
criterion_main!(micro);
