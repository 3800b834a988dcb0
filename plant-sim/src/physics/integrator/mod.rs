//! Time integration of the plant over one control period.
//!
//! | `[plant] integrator` | method | steps per period (`substeps`) | right-hand sides per step |
//! |---|---|---|---|
//! | `rk4` (default) | [`Rk4`]: classic explicit Runge-Kutta, order 4 | 10 (the friction layer needs `lambda h <= 2`) | 4 |
//! | `rk4_adaptive` | [`Rk4`], filters by exponential quadrature ([`Rk4::step_with_relaxing_aux`]) | per tick, from 1 (no joint near zero velocity) to `substeps` (inside the friction layer) | 4 |
//! | `ros34pw2` | [`RosenbrockW`]: linearly implicit, order 3, L-stable in the friction layer and the sensor filters, with error control | at most `substeps` = 1 per period, as many as `[plant] tolerance` needs | 4 (3 more per rejected step) |

pub mod rk4;
pub mod rosenbrock;

pub use rk4::Rk4;
pub use rosenbrock::{RosenbrockW, StiffPart, Tolerance};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Which method advances the plant over a control period (`[plant] integrator`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Classic RK4, explicit: as many substeps as the friction layer's stiffness requires.
    #[default]
    Rk4,
    /// ROS34PW2 (Rosenbrock-W, order 3): the friction layer and the sensor filters implicit,
    /// steps chosen by its error control within each tick.
    Ros34pw2,
    /// RK4 with as many substeps per tick as the friction layer needs at that tick (up to
    /// `substeps`, one when no joint can reach the layer), and the sensor filters integrated
    /// by exponential quadrature.
    Rk4Adaptive,
}

impl Integrator {
    /// The default number of steps per control period.
    pub fn default_substeps(self) -> u32 {
        match self {
            Integrator::Ros34pw2 => 1,
            Integrator::Rk4 | Integrator::Rk4Adaptive => 10,
        }
    }
}
