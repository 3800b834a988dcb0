//! Time integration of the plant over one control period.
//!
//! | `[plant] integrator` | method | steps per period (`substeps`) | right-hand sides per step |
//! |---|---|---|---|
//! | `rk4_adaptive` (default) | [`Rk4`], filters by exponential quadrature ([`Rk4::step_with_relaxing_aux`]) | per tick, from 1 (no joint near zero velocity) to `substeps` (default 5, inside the friction layer), `contact_substeps` (default 80) in contact | 4 |
//! | `rk4` (the reference) | [`Rk4`]: classic explicit Runge-Kutta, order 4 | 10 (an accuracy choice: the friction layer's stability needs `lambda h <= 2`, four at 1 kHz) | 4 |
//! | `ros34pw2` | [`RosenbrockW`]: linearly implicit, order 3, L-stable in the friction layer and the sensor filters, with error control | at most `substeps` = 1 per period, as many as `[plant] tolerance` needs | 4 (3 more per rejected step) |

pub mod rk4;
pub mod rosenbrock;

pub use rk4::Rk4;
pub use rosenbrock::{RosenbrockW, StiffPart, Tolerance};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The RK4 steps of a tick in contact under `rk4_adaptive` unless configured: at 80 (a step of
/// 12.5 us at 1 kHz) the contact case meets the sensor-level accuracy criterion, where 10 leave
/// the torque sensor three times beyond it (docs/benchmarks.md, "The accuracy criterion").
pub const DEFAULT_CONTACT_SUBSTEPS: u32 = 80;

/// Which method advances the plant over a control period (`[plant] integrator`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Classic RK4, explicit, the same substeps in every tick: the reference option.
    Rk4,
    /// ROS34PW2 (Rosenbrock-W, order 3): the friction layer and the sensor filters implicit,
    /// steps chosen by its error control within each tick.
    Ros34pw2,
    /// RK4 with as many substeps per tick as the friction layer needs at that tick (up to
    /// `substeps`, one when no joint can reach the layer), and the sensor filters integrated
    /// by exponential quadrature; `contact_substeps` in a tick that touches or can reach an
    /// obstacle. The default: the cheapest candidate that meets the sensor-level accuracy
    /// criterion (docs/physics.md, "Integrator").
    #[default]
    Rk4Adaptive,
}

impl Integrator {
    /// The default number of steps per control period.
    pub fn default_substeps(self) -> u32 {
        match self {
            Integrator::Ros34pw2 => 1,
            Integrator::Rk4Adaptive => 5,
            Integrator::Rk4 => 10,
        }
    }

    /// The default `contact_substeps` (used by `rk4_adaptive` only) for a given `substeps`:
    /// [`DEFAULT_CONTACT_SUBSTEPS`], or `substeps` if that is more.
    pub fn default_contact_substeps(self, substeps: u32) -> u32 {
        substeps.max(DEFAULT_CONTACT_SUBSTEPS)
    }
}
