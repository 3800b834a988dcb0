//! What the plant's physics costs per tick: forward-dynamics evaluations, integrator steps and
//! the wall time of [`crate::Plant::step`], reported in `plant_summary.json` and `summary.json`
//! as `physics`.

use std::time::Instant;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::Plant;
use crate::physics::integrator::Integrator;

/// The physics cost of a run (see the module documentation).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct PhysicsCost {
    /// The integration method (`rk4`, `rk4_adaptive` or `ros34pw2`).
    pub integrator: Option<Integrator>,
    /// Ticks measured.
    pub ticks: u64,
    /// Forward-dynamics (right-hand-side) evaluations, in total.
    pub evaluations: u64,
    /// Evaluations per tick, mean.
    pub evaluations_per_tick: f64,
    /// Accepted integrator steps per tick, mean.
    pub steps_per_tick: f64,
    /// Integrator steps rejected by the error control (ROS34PW2), in total.
    pub rejected_steps: u64,
    /// Wall time of one tick's physics, us: mean, median, 99th percentile and largest.
    pub us_per_tick_mean: f64,
    /// See `us_per_tick_mean`.
    pub us_per_tick_p50: f64,
    /// See `us_per_tick_mean`.
    pub us_per_tick_p99: f64,
    /// See `us_per_tick_mean`.
    pub us_per_tick_max: f64,
    /// How many ticks took each number of accepted integrator steps (substeps of `rk4` and
    /// `rk4_adaptive`, steps of `ros34pw2`), the step counts ascending; the last bucket,
    /// [`STEP_BUCKETS`], counts that many or more.
    pub steps_distribution: Vec<StepCount>,
    /// The friction layer's stability along the run: the largest `rate * step` met, evaluated
    /// every 100 ticks at the pose reached (crate::plant::stability).
    pub friction_layer: Option<crate::plant::stability::FrictionLayerStability>,
}

/// One bucket of [`PhysicsCost::steps_distribution`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StepCount {
    /// Accepted integrator steps in a tick.
    pub steps: u32,
    /// Ticks that took that many.
    pub ticks: u64,
}

/// Step counts of [`PhysicsCost::steps_distribution`] kept apart; more fall in the last one.
pub const STEP_BUCKETS: usize = 256;

/// Times [`Plant::step`] and keeps the counts for [`PhysicsCost`]. Recording allocates nothing.
#[derive(Debug)]
pub struct PhysicsMeter {
    histogram: Histogram<u64>,
    ticks: u64,
    /// Ticks per number of accepted steps (index = steps, the last: that many or more).
    steps: Box<[u64; STEP_BUCKETS + 1]>,
}

impl Default for PhysicsMeter {
    fn default() -> Self {
        PhysicsMeter::new()
    }
}

impl PhysicsMeter {
    /// An empty meter (ns resolution, 3 significant digits, up to 100 s per tick).
    pub fn new() -> PhysicsMeter {
        PhysicsMeter {
            histogram: Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid bounds"),
            ticks: 0,
            steps: Box::new([0; STEP_BUCKETS + 1]),
        }
    }

    /// Steps `plant` with `commands` and records the time it took.
    pub fn step(&mut self, plant: &mut Plant, commands: &[f64]) {
        let before = plant.integrator_steps().0;
        let start = Instant::now();
        plant.step(commands);
        let ns = start.elapsed().as_nanos() as u64;
        self.histogram.saturating_record(ns.max(1));
        self.ticks += 1;
        let steps = (plant.integrator_steps().0 - before) as usize;
        self.steps[steps.min(STEP_BUCKETS)] += 1;
    }

    /// The cost so far.
    pub fn cost(&self, plant: &Plant) -> PhysicsCost {
        let ticks = self.ticks.max(1) as f64;
        let (steps, rejected) = plant.integrator_steps();
        let us = |ns: u64| ns as f64 / 1000.0;
        PhysicsCost {
            integrator: Some(plant.integrator()),
            ticks: self.ticks,
            evaluations: plant.evaluations(),
            evaluations_per_tick: plant.evaluations() as f64 / ticks,
            steps_per_tick: steps as f64 / ticks,
            rejected_steps: rejected,
            us_per_tick_mean: self.histogram.mean() / 1000.0,
            us_per_tick_p50: us(self.histogram.value_at_quantile(0.5)),
            us_per_tick_p99: us(self.histogram.value_at_quantile(0.99)),
            us_per_tick_max: us(self.histogram.max()),
            steps_distribution: self
                .steps
                .iter()
                .enumerate()
                .filter(|(_, t)| **t > 0)
                .map(|(steps, &ticks)| StepCount { steps: steps as u32, ticks })
                .collect(),
            friction_layer: Some(plant.friction_layer()),
        }
    }
}
