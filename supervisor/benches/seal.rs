//! `cargo bench -p supervisor --bench seal`: the seal of a remote frame
//! (`supervisor/src/remote/seal.rs`), sealing and opening a command frame (953 bytes, the
//! largest) and a measurement frame (89 bytes), as the gateway and the remote agent do once per
//! frame. Target: both ends of a command together well under the 1 ms period (<= 10 us).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use mrm_protocol::wire::{self, FrameBuffer, MAX_FRAME};
use mrm_protocol::{JointCommand, JointMeasurement};
use supervisor::remote::seal::{Direction, Opener, Sealer, incarnation_key, random_key};

fn bench(c: &mut Criterion) {
    let key = incarnation_key(&random_key(), 1, 7);
    let mut buffer: FrameBuffer = [0; MAX_FRAME];
    let command = wire::encode(&JointCommand { tick: 9, torque_nm: 1.5, ..Default::default() }, &mut buffer).to_vec();
    let measurement = wire::encode(&JointMeasurement { tick: 9, joint: 1, ..Default::default() }, &mut buffer).to_vec();
    let mut group = c.benchmark_group("seal");
    for (name, frame) in [("command_953_bytes", &command), ("measurement_89_bytes", &measurement)] {
        let mut sealer = Sealer::new(&key, Direction::Up);
        group.bench_function(format!("seal_{name}"), |b| b.iter(|| black_box(sealer.seal(black_box(frame)))));
        let mut sealer = Sealer::new(&key, Direction::Up);
        let mut opener = Opener::new(&key, Direction::Up);
        group.bench_function(format!("seal_and_open_{name}"), |b| {
            b.iter(|| {
                let seal = sealer.seal(black_box(frame));
                black_box(opener.open(frame, Some(&seal)).is_ok())
            })
        });
    }
    group.finish();
}

criterion_group!(seal, bench);
criterion_main!(seal);
