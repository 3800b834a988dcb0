//! `mrm bench controllers`: does computing the joint controllers of an in-process run on two
//! cores pay? Per synthetic chain of n joints, the time per tick of the n controller steps
//! (`AgentCore::command`), sequentially in one thread and split over two (this thread and a
//! helper that spins for its half, handed the measurements and returning the commands once per
//! tick), on the same plant trajectory. The physics and the log are outside the timed section:
//! what is measured is what a parallel in-process runner could save.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use joint_agent::agent::AgentCore;
use mrm_protocol::{JointCommand, JointMeasurement};
use plant_sim::runtime::engine::TickEngine;
use serde::Serialize;

use super::{BenchError, median, synthetic_config};
use crate::config;

/// One chain size.
#[derive(Debug, Clone, Serialize)]
pub struct ControllersCell {
    /// Joints.
    pub joints: usize,
    /// Controllers per tick in one thread, us (median of the repeats).
    pub sequential_us: f64,
    /// The same split over two threads, handoff included, us (median).
    pub two_threads_us: f64,
    /// `sequential_us / two_threads_us`: above 1, the second core pays.
    pub speedup: f64,
}

/// Runs the benchmark for every joint count.
pub fn controllers(
    joints: &[usize],
    ticks: u64,
    repeats: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<ControllersCell>, BenchError> {
    let root = std::env::temp_dir().join(format!("mrm-bench-controllers-{}", std::process::id()));
    std::fs::create_dir_all(&root).map_err(BenchError::io(&root))?;
    let mut cells = Vec::new();
    for &n in joints {
        progress(&format!("{n} joints"));
        let path = root.join(format!("bench_{n}dof.toml"));
        let loaded = config::load_str(&synthetic_config(n, ticks), &path)?;
        let specs = crate::run::specs(&loaded, &mrm_protocol::names::RunIdentity::unique(), &root, false);
        let (mut seq, mut par) = (Vec::new(), Vec::new());
        for _ in 0..repeats {
            seq.push(time_run(&specs, ticks, false)?);
            par.push(time_run(&specs, ticks, true)?);
        }
        let (s, p) = (median(&seq), median(&par));
        cells.push(ControllersCell { joints: n, sequential_us: s, two_threads_us: p, speedup: s / p.max(1e-12) });
    }
    let _ = std::fs::remove_dir_all(&root);
    Ok(cells)
}

/// Mean us per tick of the controller section over a run of `ticks`.
fn time_run(specs: &crate::run::Specs, ticks: u64, two_threads: bool) -> Result<f64, BenchError> {
    let p = &specs.plant;
    let mut engine = TickEngine::new(&p.plant, &p.references, &p.terms, p.fallback, p.reject_above_limit_factor)
        .map_err(|e| BenchError::Argument(e.to_string()))?;
    let n = engine.dof();
    let mut cores: Vec<AgentCore> = specs.agents.iter().map(AgentCore::new).collect();
    let half = n / 2;
    let helper_cores: Vec<AgentCore> = if two_threads { cores.split_off(half) } else { Vec::new() };
    let measurements: Mutex<Vec<JointMeasurement>> = Mutex::new(vec![JointMeasurement::default(); n - cores.len()]);
    let commands: Mutex<Vec<JointCommand>> = Mutex::new(vec![JointCommand::default(); n - cores.len()]);
    let (go, done) = (AtomicU64::new(0), AtomicU64::new(0));
    let mut own = vec![JointCommand::default(); n];
    let mut slots = Vec::with_capacity(n);
    let mut timed_ns = 0u128;
    std::thread::scope(|scope| {
        if two_threads {
            let (measurements, commands, go, done) = (&measurements, &commands, &go, &done);
            let mut helper_cores = helper_cores;
            scope.spawn(move || {
                for k in 1..=ticks {
                    while go.load(Ordering::Acquire) < k {
                        std::hint::spin_loop();
                    }
                    let m = measurements.lock().expect("measurements");
                    let mut c = commands.lock().expect("commands");
                    for (i, core) in helper_cores.iter_mut().enumerate() {
                        c[i] = core.command(&m[i], 0);
                    }
                    drop((m, c));
                    done.store(k, Ordering::Release);
                }
            });
        }
        for k in 1..=ticks {
            let start = Instant::now();
            if two_threads {
                let mut m = measurements.lock().expect("measurements");
                for (i, slot) in m.iter_mut().enumerate() {
                    *slot = engine.measurement(half + i, 0, 0);
                }
                drop(m);
                go.store(k, Ordering::Release);
            }
            for (j, core) in cores.iter_mut().enumerate() {
                own[j] = core.command(&engine.measurement(j, 0, 0), 0);
            }
            if two_threads {
                while done.load(Ordering::Acquire) < k {
                    std::hint::spin_loop();
                }
                let c = commands.lock().expect("commands");
                own[half..].copy_from_slice(&c);
            }
            timed_ns += start.elapsed().as_nanos();
            slots.clear();
            slots.extend((0..n).map(|j| engine.classify(j, &own[j])));
            engine.step(&slots);
        }
    });
    Ok(timed_ns as f64 / 1000.0 / ticks as f64)
}

/// The report as a markdown table.
pub fn controllers_table(cells: &[ControllersCell]) -> String {
    let mut s = String::from("| joints | controllers, 1 thread (us/tick) | 2 threads (us/tick) | speedup |\n|---|---|---|---|\n");
    for c in cells {
        s.push_str(&format!("| {} | {:.2} | {:.2} | {:.2} |\n", c.joints, c.sequential_us, c.two_threads_us, c.speedup));
    }
    s
}
