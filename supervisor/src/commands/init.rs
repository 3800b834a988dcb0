//! `mrm init --urdf FILE`: a commented, valid configuration for a published robot.
//!
//! 1. Joints that cannot be joint modules are locked (Pinocchio's reduced model, the config's
//!    `[robot] locked_joints`): prismatic, planar and floating joints, mimic joints, and the
//!    moving joints of every branch but the one with strictly the most moving joints (all
//!    branches when several tie: a hand's fingers). Each at 0 clamped into its limits;
//!    `--lock NAME=VALUE` overrides.
//! 2. Every moving joint starts at 0 if 0 is well inside its limits (10 % of the range from
//!    either end), else at mid-range; its reference is the paper's cosine,
//!    `q0 + A (1 - cos(2 pi t / 8 s))`, swinging 0.4 rad (at most 30 % of the range) towards
//!    the side with more room, never closer than 5 % of the range to a limit.
//! 3. The static gravity load of each joint is the largest `|G_i(q)|` over a Halton sample of
//!    4096 configurations inside the limits (continuous joints over a full turn). Each joint
//!    gets the module of smallest peak torque that holds it: load <= continuous torque (when
//!    rated) and load <= peak / margin (`--margin`, default 2).
//! 4. Controllers use the `module_scaled` profile (docs/controller.md); the RK4 substeps are
//!    the plant's minimum for the friction layer, x 1.25, at least 10.
//!
//! The file is written only if it loads as a valid configuration, and never over an
//! existing file.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use plant_sim::dynamics::Dynamics;
use plant_sim::model::assembly::ModuleType;
use plant_sim::model::urdf::{JointKind, UrdfError, UrdfOptions, joint_table, load_urdf_with};
use plant_sim::model::{RobotModel, RotorModel};

use crate::config::{self, ConfigError};

/// The catalogue shipped with `mrm` (`configs/modules/harmonic_drive_sha.toml`).
pub const BUILTIN_CATALOGUE: &str = include_str!("../../../configs/modules/harmonic_drive_sha.toml");
/// Its name in messages and comments.
pub const BUILTIN_CATALOGUE_NAME: &str = "configs/modules/harmonic_drive_sha.toml";

/// What `mrm init` is asked to do.
#[derive(Clone, Debug)]
pub struct InitOptions {
    /// The robot description.
    pub urdf: PathBuf,
    /// The configuration file to write.
    pub out: PathBuf,
    /// Another catalogue (TOML with `[modules.NAME]` sections), instead of the built-in one.
    pub catalogue: Option<PathBuf>,
    /// Locks given by the user, `NAME = VALUE`.
    pub locks: BTreeMap<String, f64>,
    /// Peak torque over static gravity load that a module must leave.
    pub margin: f64,
    /// `run.duration_s` of the written file, s.
    pub duration_s: f64,
    /// Balance link inertias that violate the triangle inequality (`[robot] balance_inertia`).
    pub balance_inertia: bool,
}

/// Everything that can go wrong.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    /// The URDF is refused.
    #[error("{0}")]
    Urdf(#[from] UrdfError),
    /// The catalogue cannot be read or parsed.
    #[error("{file}: {message}")]
    Catalogue {
        /// The catalogue.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// No module of the catalogue holds a joint's load.
    #[error(
        "joint '{joint}' holds a static gravity load of {load_nm:.1} N m; the largest module of {catalogue} holds {best_nm:.1} N m \
         (continuous torque, and peak / margin {margin}); add a larger module with --catalogue, or lower --margin"
    )]
    NoModuleHolds {
        /// The joint.
        joint: String,
        /// Its load, N m.
        load_nm: f64,
        /// The catalogue's best capacity, N m.
        best_nm: f64,
        /// The catalogue.
        catalogue: String,
        /// The margin.
        margin: f64,
    },
    /// The output exists.
    #[error("{}: exists; choose another --out or remove it", .0.display())]
    Exists(PathBuf),
    /// A `--lock`, `--margin` or `--duration` argument is not valid.
    #[error("{0}")]
    BadArgument(String),
    /// The generated configuration does not load (a bug: reported with the text).
    #[error("the generated configuration is not valid: {0}")]
    Invalid(Box<ConfigError>),
    /// Writing failed.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// One joint's choice, for the report.
#[derive(Clone, Debug, PartialEq)]
pub struct JointChoice {
    /// Joint name.
    pub name: String,
    /// Static gravity load, N m.
    pub load_nm: f64,
    /// Module chosen.
    pub module: String,
    /// Its capacity (min of continuous and peak / margin), N m.
    pub capacity_nm: f64,
    /// Initial position, rad.
    pub q0_rad: f64,
    /// Reference amplitude (cosine), rad.
    pub amplitude_rad: f64,
}

/// What was written.
#[derive(Clone, Debug)]
pub struct InitReport {
    /// The configuration file.
    pub out: PathBuf,
    /// Locked joints with their value and why.
    pub locked: Vec<(String, f64, String)>,
    /// Per moving joint.
    pub joints: Vec<JointChoice>,
    /// RK4 substeps chosen.
    pub substeps: u32,
}

/// Parses `NAME=VALUE`.
pub fn parse_lock(spec: &str) -> Result<(String, f64), InitError> {
    let (name, value) =
        spec.split_once('=').ok_or_else(|| InitError::BadArgument(format!("--lock {spec}: expected NAME=VALUE")))?;
    let v: f64 = value
        .trim()
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite())
        .ok_or_else(|| InitError::BadArgument(format!("--lock {spec}: `{value}` is not a finite number")))?;
    Ok((name.trim().to_string(), v))
}

/// The catalogue's modules with the comment lines that follow each `[modules.NAME]` header.
fn read_catalogue(text: &str, file: &str) -> Result<Vec<(String, ModuleType, Vec<String>)>, InitError> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Catalogue {
        modules: BTreeMap<String, ModuleType>,
    }
    let parsed: Catalogue =
        toml::from_str(text).map_err(|e| InitError::Catalogue { file: file.to_string(), message: e.to_string() })?;
    let mut comments: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        let t = line.trim();
        if let Some(name) = t.strip_prefix("[modules.").and_then(|r| r.strip_suffix(']')) {
            current = Some(name.to_string());
            comments.insert(name.to_string(), Vec::new());
        } else if let (Some(c), Some(comment)) = (&current, t.strip_prefix('#')) {
            comments.get_mut(c).expect("inserted").push(comment.trim().to_string());
        } else {
            current = None;
        }
    }
    let mut out: Vec<_> =
        parsed.modules.into_iter().map(|(name, m)| (name.clone(), m, comments.remove(&name).unwrap_or_default())).collect();
    if out.is_empty() {
        return Err(InitError::Catalogue { file: file.to_string(), message: "no [modules.NAME] section".into() });
    }
    out.sort_by(|a, b| peak_nm(&a.1).total_cmp(&peak_nm(&b.1)));
    Ok(out)
}

fn peak_nm(m: &ModuleType) -> f64 {
    m.motor_torque_limit_nm * m.gear_ratio
}

fn capacity_nm(m: &ModuleType, margin: f64) -> f64 {
    (peak_nm(m) / margin).min(m.continuous_torque_nm.unwrap_or(f64::INFINITY))
}

fn clamp_zero(lower: f64, upper: f64) -> f64 {
    0.0_f64.clamp(lower, upper)
}

/// Locks for every joint that cannot be a joint module, and for every branch but the one with
/// the most moving joints. User locks win.
fn automatic_locks(joints: &[plant_sim::model::urdf::UrdfJoint], user: &BTreeMap<String, f64>) -> Vec<(String, f64, String)> {
    let mut locked: Vec<(String, f64, String)> = user.iter().map(|(k, v)| (k.clone(), *v, "--lock".to_string())).collect();
    let is_locked = |locked: &[(String, f64, String)], n: &str| locked.iter().any(|(k, _, _)| k == n);
    for j in joints {
        if is_locked(&locked, &j.name) || j.kind == JointKind::Fixed {
            continue;
        }
        let why = match (j.kind, &j.mimics) {
            (JointKind::Prismatic, _) => "prismatic: not a revolute module",
            (JointKind::Planar, _) => "planar: not a revolute module",
            (JointKind::Floating, _) => "floating: the base is bolted to the world",
            (_, Some(_)) => "mimic joint: not an independent module",
            _ => continue,
        };
        let value = match j.kind {
            JointKind::Planar | JointKind::Floating => 0.0,
            _ => clamp_zero(j.lower, j.upper),
        };
        // A mimic joint whose leader is locked follows it in the loader.
        if j.mimics.as_ref().is_some_and(|l| is_locked(&locked, l)) {
            continue;
        }
        locked.push((j.name.clone(), value, why.to_string()));
    }
    // Branches: keep, at every link, the child subtree with the most moving joints.
    let moving = |locked: &[(String, f64, String)], j: &plant_sim::model::urdf::UrdfJoint| {
        matches!(j.kind, JointKind::Revolute | JointKind::Continuous)
            && !is_locked(locked, &j.name)
            && !j.mimics.as_ref().is_some_and(|l| is_locked(locked, l))
    };
    fn count(
        joints: &[plant_sim::model::urdf::UrdfJoint],
        link: &str,
        moving: &dyn Fn(&plant_sim::model::urdf::UrdfJoint) -> bool,
    ) -> usize {
        joints.iter().filter(|j| j.parent == link).map(|j| usize::from(moving(j)) + count(joints, &j.child, moving)).sum()
    }
    let children: Vec<&str> = joints.iter().map(|j| j.child.as_str()).collect();
    let Some(root) = joints.iter().map(|j| j.parent.as_str()).find(|p| !children.contains(p)) else { return locked };
    let mut frontier = vec![root.to_string()];
    while let Some(link) = frontier.pop() {
        let snapshot = locked.clone();
        let mv = |j: &plant_sim::model::urdf::UrdfJoint| moving(&snapshot, j);
        let kids: Vec<&plant_sim::model::urdf::UrdfJoint> = joints.iter().filter(|j| j.parent == link).collect();
        let sizes: Vec<usize> = kids.iter().map(|j| usize::from(mv(j)) + count(joints, &j.child, &mv)).collect();
        // The strictly largest branch continues the chain; equal branches (a hand's fingers,
        // two arms) are all locked: which to keep is the user's call (--lock).
        let largest = sizes.iter().copied().max().unwrap_or(0);
        let keep = match sizes.iter().filter(|&&z| z == largest).count() {
            1 if largest > 0 => sizes.iter().position(|&z| z == largest),
            _ => None,
        };
        for (k, j) in kids.iter().enumerate() {
            if sizes[k] == 0 {
                continue;
            }
            if Some(k) == keep {
                frontier.push(j.child.clone());
                continue;
            }
            // Lock every moving joint of this side branch.
            let mut stack = vec![(*j).clone()];
            while let Some(b) = stack.pop() {
                if mv(&b) {
                    locked.push((b.name.clone(), clamp_zero(b.lower, b.upper), format!("side branch at link '{link}'")));
                }
                stack.extend(joints.iter().filter(|c| c.parent == b.child).cloned());
            }
        }
    }
    locked
}

/// Start position and cosine amplitude inside `[lower, upper]` (see the module docs).
fn start_and_swing(lower: f64, upper: f64) -> (f64, f64) {
    const SWING: f64 = 0.4;
    if !(lower.is_finite() && upper.is_finite()) {
        return (clamp_zero(lower, upper), SWING / 2.0);
    }
    let w = upper - lower;
    let q0 = if lower + 0.1 * w <= 0.0 && 0.0 <= upper - 0.1 * w { 0.0 } else { 0.5 * (lower + upper) };
    let up = (upper - q0 - 0.05 * w).max(0.0);
    let down = (q0 - lower - 0.05 * w).max(0.0);
    let swing = SWING.min(0.3 * w);
    if up >= down { (q0, 0.5 * swing.min(up)) } else { (q0, -0.5 * swing.min(down)) }
}

/// The radical inverse of `k` in `base` (Halton sequence).
fn halton(mut k: u64, base: u64) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while k > 0 {
        f /= base as f64;
        r += f * (k % base) as f64;
        k /= base;
    }
    r
}

const PRIMES: [u64; 32] = [
    2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97, 101, 103, 107, 109, 113, 127,
    131,
];

/// The largest `|G_i(q)|` per joint over `samples` Halton configurations inside the limits
/// (continuous joints over [-pi, pi]) and the start pose.
pub fn static_gravity_load(model: &RobotModel, start: &[f64], samples: u64) -> Vec<f64> {
    let n = model.dof();
    let mut dynamics = Dynamics::new(model.clone().with_rotor_model(RotorModel::None));
    let range: Vec<(f64, f64)> = model
        .joints
        .iter()
        .map(|j| {
            let (lo, hi) = (j.limits.lower_rad, j.limits.upper_rad);
            if lo.is_finite() && hi.is_finite() { (lo, hi) } else { (-std::f64::consts::PI, std::f64::consts::PI) }
        })
        .collect();
    let mut load: Vec<f64> = dynamics.gravity(start).iter().map(|g| g.abs()).collect();
    let mut q = vec![0.0; n];
    for k in 1..=samples {
        for i in 0..n {
            q[i] = range[i].0 + (range[i].1 - range[i].0) * halton(k, PRIMES[i % PRIMES.len()]);
        }
        for (l, g) in load.iter_mut().zip(dynamics.gravity(&q)) {
            *l = l.max(g.abs());
        }
    }
    load
}

/// `to` relative to the directory `from_dir`, when both resolve; else `to` made absolute.
fn relative_to(from_dir: &Path, to: &Path) -> PathBuf {
    let (Ok(from), Ok(to_abs)) = (from_dir.canonicalize(), to.canonicalize()) else { return to.to_path_buf() };
    let a: Vec<Component> = from.components().collect();
    let b: Vec<Component> = to_abs.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..a.len() {
        out.push("..");
    }
    for c in &b[common..] {
        out.push(c);
    }
    out
}

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

fn module_section(name: &str, m: &ModuleType, comments: &[String]) -> String {
    let mut out = format!("\n[modules.{name}]\n");
    for c in comments {
        let _ = writeln!(out, "# {c}");
    }
    let _ = writeln!(out, "rotor_inertia_kgm2 = {:?}", m.rotor_inertia_kgm2);
    let _ = writeln!(out, "gear_ratio = {:?}", m.gear_ratio);
    let _ = writeln!(out, "motor_torque_limit_nm = {:?}", m.motor_torque_limit_nm);
    if let Some(c) = m.continuous_torque_nm {
        let _ = writeln!(out, "continuous_torque_nm = {c:?}");
    }
    if let Some(v) = m.max_velocity_rad_s {
        let _ = writeln!(out, "max_velocity_rad_s = {v:?}");
    }
    let f = &m.friction;
    let _ = writeln!(
        out,
        "friction = {{ viscous_nm_s_per_rad = {:?}, coulomb_nm = {:?}, coulomb_variation = {:?}, coulomb_variation_period_s = {:?}, \
         stribeck_nm = {:?}, stribeck_shape_s2_per_rad2 = {:?}, position_amplitude_nm = {:?}, position_frequency = {:?}, \
         regularization_velocity_rad_s = {:?} }}",
        f.viscous_nm_s_per_rad,
        f.coulomb_nm,
        f.coulomb_variation,
        f.coulomb_variation_period_s,
        f.stribeck_nm,
        f.stribeck_shape_s2_per_rad2,
        f.position_amplitude_nm,
        f.position_frequency,
        f.regularization_velocity_rad_s
    );
    let s = &m.torque_sensor;
    let _ = writeln!(
        out,
        "torque_sensor = {{ cutoff_hz = {:?}, delay_samples = {}, noise_std_nm = {:?}, bias_nm = {:?} }}",
        s.cutoff_hz, s.delay_samples, s.noise_std_nm, s.bias_nm
    );
    out
}

/// Writes the configuration (see the module docs).
pub fn init(opts: &InitOptions) -> Result<InitReport, InitError> {
    if !(opts.margin.is_finite() && opts.margin >= 1.0) {
        return Err(InitError::BadArgument(format!("--margin {}: must be >= 1", opts.margin)));
    }
    if !(opts.duration_s.is_finite() && opts.duration_s > 0.0) {
        return Err(InitError::BadArgument(format!("--duration {}: must be > 0 s", opts.duration_s)));
    }
    if opts.out.exists() {
        return Err(InitError::Exists(opts.out.clone()));
    }
    let (catalogue_text, catalogue_name) = match &opts.catalogue {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| InitError::Catalogue { file: p.display().to_string(), message: e.to_string() })?,
            p.display().to_string(),
        ),
        None => (BUILTIN_CATALOGUE.to_string(), BUILTIN_CATALOGUE_NAME.to_string()),
    };
    let catalogue = read_catalogue(&catalogue_text, &catalogue_name)?;
    let text = std::fs::read_to_string(&opts.urdf).map_err(|source| UrdfError::Io { file: opts.urdf.clone(), source })?;
    let table = joint_table(&text, &opts.urdf)?;
    let locked = automatic_locks(&table, &opts.locks);
    let urdf_options = UrdfOptions {
        locked_joints: locked.iter().map(|(k, v, _)| (k.clone(), *v)).collect(),
        balance_inertia: opts.balance_inertia,
    };
    let model = load_urdf_with(&opts.urdf, &urdf_options)?;

    let starts: Vec<(f64, f64)> = model.joints.iter().map(|j| start_and_swing(j.limits.lower_rad, j.limits.upper_rad)).collect();
    let q0: Vec<f64> = starts.iter().map(|s| s.0).collect();
    let loads = static_gravity_load(&model, &q0, 4096);
    let mut choices = Vec::with_capacity(model.dof());
    for (i, j) in model.joints.iter().enumerate() {
        let pick = catalogue.iter().find(|(_, m, _)| capacity_nm(m, opts.margin) >= loads[i]);
        let Some((name, m, _)) = pick else {
            let best = catalogue.iter().map(|(_, m, _)| capacity_nm(m, opts.margin)).fold(0.0, f64::max);
            return Err(InitError::NoModuleHolds {
                joint: j.name.clone(),
                load_nm: loads[i],
                best_nm: best,
                catalogue: catalogue_name,
                margin: opts.margin,
            });
        };
        choices.push(JointChoice {
            name: j.name.clone(),
            load_nm: loads[i],
            module: name.clone(),
            capacity_nm: capacity_nm(m, opts.margin),
            q0_rad: starts[i].0,
            amplitude_rad: starts[i].1,
        });
    }
    let out_dir = opts.out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let urdf_rel = relative_to(out_dir, &opts.urdf);
    let render = |substeps: u32| render_config(&model, &urdf_rel, &locked, &choices, &catalogue, &catalogue_name, opts, substeps);
    // Load once with ample substeps to learn the plant's minimum, then write the final file.
    let probe = render(10_000);
    let loaded = config::load_str(&probe, &opts.out).map_err(|e| InitError::Invalid(Box::new(e)))?;
    let minimum = loaded.plant.minimum_substeps().unwrap_or(10);
    let substeps = ((minimum as f64 * 1.25).ceil() as u32).max(10);
    let text = render(substeps);
    config::load_str(&text, &opts.out).map_err(|e| InitError::Invalid(Box::new(e)))?;
    std::fs::create_dir_all(out_dir).map_err(|source| InitError::Io { file: out_dir.to_path_buf(), source })?;
    // Never over a file that appeared meanwhile: create_new.
    use std::io::Write as _;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&opts.out)
        .map_err(|source| InitError::Io { file: opts.out.clone(), source })?;
    f.write_all(text.as_bytes()).map_err(|source| InitError::Io { file: opts.out.clone(), source })?;
    Ok(InitReport { out: opts.out.clone(), locked, joints: choices, substeps })
}

#[allow(clippy::too_many_arguments)]
fn render_config(
    model: &RobotModel,
    urdf_rel: &Path,
    locked: &[(String, f64, String)],
    choices: &[JointChoice],
    catalogue: &[(String, ModuleType, Vec<String>)],
    catalogue_name: &str,
    opts: &InitOptions,
    substeps: u32,
) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "# Written by `mrm init --urdf {}` (mrm {}).", opts.urdf.display(), env!("CARGO_PKG_VERSION"));
    let _ = writeln!(t, "# Robot '{}': {} moving joints. Edit freely: docs/config.md lists every key.", model.name, model.dof());
    let _ = writeln!(t, "#");
    let _ = writeln!(
        t,
        "# Modules from {catalogue_name}: each joint has the module of smallest peak torque that holds its static\n\
         # gravity load (largest |G_i(q)| over 4096 configurations inside the limits): load <= continuous torque\n\
         # and <= peak / {}.",
        opts.margin
    );
    let _ = writeln!(t, "#\n# joint                       load N m   module          holds N m");
    for c in choices {
        let _ = writeln!(t, "#   {:<26} {:>8.2}   {:<15} {:>8.1}", c.name, c.load_nm, c.module, c.capacity_nm);
    }
    let _ = writeln!(
        t,
        "#\n# Controllers: profile `module_scaled`, the paper's 1 kHz-safe gains carried over to each module with the"
    );
    let _ = writeln!(t, "# same closed-loop rates and the same bounds relative to its torque (docs/controller.md).");
    let _ = writeln!(t, "\nname = {}", toml_string(&model.name));
    let _ = writeln!(t, "description = {}", toml_string(&format!("{} with modules chosen by mrm init", model.name)));
    let _ = writeln!(t, "\n[run]\nduration_s = {:?}\ncontrol_rate_hz = 1000.0\nseed = 1\nmode = \"lockstep\"", opts.duration_s);
    let _ = writeln!(
        t,
        "\n[plant]\nsubsteps = {substeps}              # the friction layer needs >= {} RK4 steps per 1 ms tick (x 1.25, at least 10)\nrotor_model = \"exact\"",
        (substeps as f64 / 1.25).floor().max(1.0)
    );
    let _ = writeln!(t, "\n[robot]\nurdf = {}", toml_string(&urdf_rel.display().to_string()));
    if !locked.is_empty() {
        let _ = writeln!(t, "# Locked (fixed at the value; their links merge into the parent body):");
        for (k, v, why) in locked {
            let _ = writeln!(t, "#   {k} = {v}: {why}");
        }
        let entries: Vec<String> = locked.iter().map(|(k, v, _)| format!("{} = {v:?}", toml_key(k))).collect();
        let _ = writeln!(t, "locked_joints = {{ {} }}", entries.join(", "));
    }
    if opts.balance_inertia {
        let _ =
            writeln!(t, "# Link inertias that violate the triangle inequality are balanced (docs/config.md, `balance_inertia`):");
        for note in &model.balanced_inertias {
            let _ = writeln!(t, "#   {note}");
        }
        if model.balanced_inertias.is_empty() {
            let _ = writeln!(t, "#   (none of this URDF's needs it)");
        }
        let _ = writeln!(t, "balance_inertia = true");
    }
    let mut used: Vec<&str> = choices.iter().map(|c| c.module.as_str()).collect();
    used.sort();
    used.dedup();
    for (name, m, comments) in catalogue.iter().filter(|(n, _, _)| used.contains(&n.as_str())) {
        t.push_str(&module_section(name, m, comments));
    }
    for (c, j) in choices.iter().zip(&model.joints) {
        let limits = if j.limits.lower_rad.is_finite() {
            format!("limits [{:.4}, {:.4}] rad", j.limits.lower_rad, j.limits.upper_rad)
        } else {
            "continuous".to_string()
        };
        let _ = writeln!(t, "\n[[joint]]    # {limits}; static load {:.2} N m", c.load_nm);
        let _ = writeln!(t, "name = {}", toml_string(&c.name));
        let _ = writeln!(t, "module = {}", toml_string(&c.module));
        let _ = writeln!(
            t,
            "reference = {{ kind = \"cosine\", offset_rad = {:?}, amplitude_rad = {:?}, period_s = 8.0 }}",
            c.q0_rad, c.amplitude_rad
        );
        let _ = writeln!(t, "controller = {{ profile = \"module_scaled\" }}");
    }
    t
}

/// A TOML key, quoted when it is not bare.
fn toml_key(k: &str) -> String {
    if !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        k.to_string()
    } else {
        toml_string(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_are_inside_the_limits_and_swing_towards_the_room() {
        assert_eq!(start_and_swing(-3.0, 3.0), (0.0, 0.2));
        // Kinova Jaco2 joint 2: [0.82, 5.46]: 0 is outside, start mid-range.
        let (q0, a) = start_and_swing(0.82, 5.46);
        assert!((q0 - 0.5 * (0.82 + 5.46)).abs() < 1e-12 && a.abs() == 0.2);
        // Panda joint 4: [-3.07, -0.07]: 0 too close to the upper limit; mid-range, swing down or up.
        let (q0, a) = start_and_swing(-3.0718, -0.0698);
        assert!((q0 - 0.5 * (-3.0718 - 0.0698)).abs() < 1e-12 && a.abs() <= 0.2);
        // A narrow joint: at most 30 % of the range, inside 5 % of either end.
        let (q0, a) = start_and_swing(0.0, 0.5);
        assert!(q0 + 2.0 * a <= 0.5 - 0.025 + 1e-12 && q0 + 2.0 * a >= 0.025 - 1e-12 && (2.0 * a).abs() <= 0.15 + 1e-12);
        assert_eq!(start_and_swing(f64::NEG_INFINITY, f64::INFINITY), (0.0, 0.2));
    }

    #[test]
    fn the_builtin_catalogue_parses_and_is_sorted_by_peak_torque() {
        let c = read_catalogue(BUILTIN_CATALOGUE, BUILTIN_CATALOGUE_NAME).unwrap();
        assert!(c.len() >= 4, "at least three data-sheet sizes and the paper's module");
        assert!(c.windows(2).all(|w| peak_nm(&w[0].1) <= peak_nm(&w[1].1)));
        assert_eq!(c[0].0, "paper_module");
        for (name, m, comments) in &c[1..] {
            assert!(comments.iter().any(|l| l.starts_with("Source:")), "{name} cites its data sheet");
            assert!(m.continuous_torque_nm.is_some() && m.max_velocity_rad_s.is_some(), "{name}");
        }
    }

    #[test]
    fn halton_points_cover_the_unit_interval() {
        let mut v: Vec<f64> = (1..=64).map(|k| halton(k, 2)).collect();
        v.sort_by(f64::total_cmp);
        assert!(v.windows(2).all(|w| w[1] - w[0] <= 1.0 / 32.0 + 1e-12));
    }
}
