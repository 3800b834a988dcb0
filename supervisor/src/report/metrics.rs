//! The report's per-joint metrics, computed in two streaming passes over the run log beside
//! the collision-free run's (memory does not grow with the run): the first gathers sums, peaks
//! and the log length, the second what depends on them (settling against a peak, the critic
//! weights at each tenth of the run, the last second).

use mrm_protocol::record::{JointRecord, RecordSchema, TickRecord};
use serde::Serialize;

/// Metrics of one joint.
#[derive(Debug, Clone, Serialize)]
pub struct JointMetrics {
    /// Joint name.
    pub name: String,
    /// Largest |e| after the collision, rad.
    pub peak_abs_e_after_collision_rad: Option<f64>,
    /// Largest |e_dot| after the collision, rad/s.
    pub peak_abs_e_dot_after_collision_rad_s: Option<f64>,
    /// Largest |q - q_collision_free| after the collision, rad.
    pub peak_collision_deviation_rad: Option<f64>,
    /// From the collision until the deviation stays below 10 % of its peak, s.
    pub deviation_settling_time_s: Option<f64>,
    /// Largest |qd - qd_collision_free| after the collision, rad/s.
    pub peak_velocity_deviation_rad_s: Option<f64>,
    /// From the collision until the velocity deviation stays below 10 % of its peak, s.
    pub velocity_deviation_settling_time_s: Option<f64>,
    /// From the collision until the velocity deviation first falls below 10 % of its peak, s.
    pub velocity_deviation_first_below_s: Option<f64>,
    /// RMS of u1 (eq. 18), u2f (eq. 23), u2h (eq. 29) and u3 (eq. 43) over the run, N m
    /// (motor side; ticks in fallback left out). `None` for a controller that does not log
    /// them (the paper's terms), as for the three below.
    pub rms_terms_nm: Option<[f64; 4]>,
    /// The critic weight w_c1 at 10 %, 20 %, ..., 100 % of the run, with the times, s (empty
    /// for a controller without critic weights).
    pub critic_w1_history: Vec<(f64, f64)>,
    /// RMS e before the collision (whole run without one), rad.
    pub rms_e_before_rad: f64,
    /// RMS e after the collision, rad.
    pub rms_e_after_rad: Option<f64>,
    /// Largest |tau_applied|, N m (motor side).
    pub peak_torque_nm: f64,
    /// RMS tau_applied, N m.
    pub rms_torque_nm: f64,
    /// Total variation of the applied torque per second, N m/s.
    pub chattering_index_nm_per_s: f64,
    /// Critic weights at the last tick.
    pub critic_weights_end: Option<[f64; 5]>,
    /// Largest change of a critic weight over the last 2 s.
    pub critic_weight_drift_last_2s: Option<f64>,
    /// RMS of the HJI residual over the first second.
    pub hji_rms_first_s: Option<f64>,
    /// RMS of the HJI residual over the last second.
    pub hji_rms_last_s: Option<f64>,
}

/// Root mean square of the finite values (0 when there are none).
#[derive(Debug, Clone, Copy, Default)]
pub struct Rms {
    sum_sq: f64,
    count: u64,
}

impl Rms {
    /// Adds `x` (skipped when not finite).
    pub fn add(&mut self, x: f64) {
        if x.is_finite() {
            self.sum_sq += x * x;
            self.count += 1;
        }
    }

    /// The RMS so far.
    pub fn value(&self) -> f64 {
        if self.count == 0 { 0.0 } else { (self.sum_sq / self.count as f64).sqrt() }
    }
}

/// A deviation from a reference after the collision: its peak (first pass), then when it first
/// falls and last rises past 10 % of that peak (second pass).
#[derive(Debug, Clone, Copy, Default)]
struct Deviation {
    /// Ticks compared (from the collision to the end of the shorter log).
    ticks: u64,
    peak: f64,
    /// First tick (from the collision) where the peak is reached.
    peak_at: u64,
    first_below: Option<u64>,
    last_above: Option<u64>,
}

impl Deviation {
    fn first_pass(&mut self, i: u64, d: f64) {
        self.ticks = i + 1;
        if d > self.peak {
            self.peak = d;
            self.peak_at = i;
        }
    }

    fn threshold(&self) -> f64 {
        (0.1 * self.peak).max(1e-12)
    }

    fn second_pass(&mut self, i: u64, d: f64) {
        let thr = self.threshold();
        if self.first_below.is_none() && i >= self.peak_at && d <= thr {
            self.first_below = Some(i);
        }
        if d > thr {
            self.last_above = Some(i);
        }
    }

    /// From the collision until the deviation stays below 10 % of its peak, s (`None`: not
    /// within the log).
    fn settling_s(&self, period: f64) -> Option<f64> {
        match self.last_above {
            None => Some(0.0),
            Some(i) if i + 1 < self.ticks => Some((i + 1) as f64 * period),
            Some(_) => None,
        }
    }
}

/// One joint's accumulators.
#[derive(Debug, Clone, Default)]
struct Joint {
    peak_e_after: f64,
    peak_ed_after: f64,
    position: Deviation,
    velocity: Deviation,
    terms: [Rms; 4],
    e_before: Rms,
    e_after: Rms,
    peak_tau: f64,
    tau: Rms,
    tau_variation: f64,
    last_tau: Option<f64>,
    hji_first: Rms,
    hji_last: Rms,
    weights_end: [f64; 5],
    weights_back: Option<[f64; 5]>,
    w1_history: Vec<(f64, f64)>,
}

/// Where the run's phases fall, in ticks.
#[derive(Debug, Clone, Copy)]
struct Marks {
    collision_tick: u64,
    one_s: u64,
    two_s: u64,
}

/// Where the paper's terms are in each joint's records: `None` where the joint's controller
/// declares no such term (its values then read as NaN, shown as `-`/null).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PaperTerms {
    /// u1, u2f, u2h, u3.
    pub torques: [Option<usize>; 4],
    /// hji_residual.
    pub hji_residual: Option<usize>,
    /// wc1..wc5.
    pub critic_weights: [Option<usize>; 5],
}

impl PaperTerms {
    /// The paper's terms of every joint of `schema`.
    pub fn of(schema: &RecordSchema) -> Vec<PaperTerms> {
        (0..schema.joints.len())
            .map(|j| {
                let at = |name: &str| schema.term_index(j, name);
                PaperTerms {
                    torques: ["u1", "u2f", "u2h", "u3"].map(at),
                    hji_residual: at("hji_residual"),
                    critic_weights: ["wc1", "wc2", "wc3", "wc4", "wc5"].map(at),
                }
            })
            .collect()
    }

    /// u1, u2f, u2h, u3 of `r`.
    pub fn torques(&self, r: &JointRecord) -> [f64; 4] {
        self.torques.map(|k| r.terms.at(k))
    }

    /// The HJI residual of `r`.
    pub fn hji_residual(&self, r: &JointRecord) -> f64 {
        r.terms.at(self.hji_residual)
    }

    /// The critic weights of `r`.
    pub fn critic_weights(&self, r: &JointRecord) -> [f64; 5] {
        self.critic_weights.map(|k| r.terms.at(k))
    }
}

/// Computes the metrics of every joint in two passes over `(run record, collision-free record)`
/// pairs, tick 0 first; `collision_s` is the first collision's start. Also returns the number of
/// run records.
pub fn compute(
    schema: &RecordSchema,
    period: f64,
    collision_s: Option<f64>,
    first_pass: impl Iterator<Item = (TickRecord, Option<TickRecord>)>,
    second_pass: impl Iterator<Item = (TickRecord, Option<TickRecord>)>,
) -> (Vec<JointMetrics>, u64) {
    let names = &schema.joints;
    let paper = PaperTerms::of(schema);
    let n = names.len();
    let marks = Marks {
        collision_tick: collision_s.map(|t| (t / period).round() as u64).unwrap_or(u64::MAX),
        one_s: (1.0 / period).round() as u64,
        two_s: (2.0 / period).round() as u64,
    };
    let mut joints = vec![Joint::default(); n];
    let mut ticks = 0u64;
    let mut compared = false;
    for (k, (rec, free)) in first_pass.enumerate() {
        let k = k as u64;
        ticks = k + 1;
        let after = k >= marks.collision_tick;
        for (j, acc) in joints.iter_mut().enumerate() {
            let Some(r) = rec.joints.get(j) else { continue };
            let terms = &paper[j];
            let (e, ed) = (r.q - r.q_des, r.qd - r.qd_des);
            if after {
                acc.peak_e_after = acc.peak_e_after.max(e.abs());
                acc.peak_ed_after = acc.peak_ed_after.max(ed.abs());
                acc.e_after.add(e);
                if let Some(f) = free.as_ref().and_then(|f| f.joints.get(j)) {
                    let i = k - marks.collision_tick;
                    acc.position.first_pass(i, (r.q - f.q).abs());
                    acc.velocity.first_pass(i, (r.qd - f.qd).abs());
                    compared = true;
                }
            } else {
                acc.e_before.add(e);
            }
            for (t, v) in acc.terms.iter_mut().zip(terms.torques(r)) {
                t.add(v);
            }
            acc.peak_tau = acc.peak_tau.max(r.tau_applied.abs());
            acc.tau.add(r.tau_applied);
            if let Some(last) = acc.last_tau {
                acc.tau_variation += (r.tau_applied - last).abs();
            }
            acc.last_tau = Some(r.tau_applied);
            if k < marks.one_s {
                acc.hji_first.add(terms.hji_residual(r));
            }
            acc.weights_end = terms.critic_weights(r);
        }
    }
    // Ticks at each tenth of the run, and 2 s before its end.
    let tenths: Vec<u64> = (1..=10).map(|tenth| (tenth * ticks / 10).saturating_sub(1)).collect();
    let back = ticks.saturating_sub(1).saturating_sub(marks.two_s);
    for (k, (rec, free)) in second_pass.enumerate() {
        let k = k as u64;
        for (j, acc) in joints.iter_mut().enumerate() {
            let Some(r) = rec.joints.get(j) else { continue };
            let terms = &paper[j];
            if k >= marks.collision_tick
                && let Some(f) = free.as_ref().and_then(|f| f.joints.get(j))
            {
                let i = k - marks.collision_tick;
                acc.position.second_pass(i, (r.q - f.q).abs());
                acc.velocity.second_pass(i, (r.qd - f.qd).abs());
            }
            for _ in tenths.iter().filter(|&&t| t == k) {
                acc.w1_history.push((rec.t, terms.critic_weights(r)[0]));
            }
            if k == back {
                acc.weights_back = Some(terms.critic_weights(r));
            }
            if k >= ticks.saturating_sub(marks.one_s) {
                acc.hji_last.add(terms.hji_residual(r));
            }
        }
    }
    let after = marks.collision_tick < ticks;
    let duration = (ticks.max(2) - 1) as f64 * period;
    let compared = after && compared;
    let span = Span { after, compared, period, duration };
    let metrics = joints.into_iter().zip(names).zip(&paper).map(|((acc, name), terms)| acc.finish(name, terms, span)).collect();
    (metrics, ticks)
}

/// What the metrics of every joint share: whether the run went past the collision, whether a
/// collision-free log was compared, the period and the run's length, s.
#[derive(Clone, Copy)]
struct Span {
    after: bool,
    compared: bool,
    period: f64,
    duration: f64,
}

impl Joint {
    /// The metrics of a joint from its accumulated sums; the paper-term metrics only if its
    /// controller logs those terms.
    fn finish(self, name: &str, terms: &PaperTerms, span: Span) -> JointMetrics {
        let Span { after, compared, period, duration } = span;
        let acc = self;
        let has_torques = terms.torques.iter().all(Option::is_some);
        let has_weights = terms.critic_weights.iter().all(Option::is_some);
        let has_hji = terms.hji_residual.is_some();
        let w_back = acc.weights_back.unwrap_or(acc.weights_end);
        let drift = acc.weights_end.iter().zip(&w_back).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        JointMetrics {
            name: name.to_string(),
            peak_abs_e_after_collision_rad: after.then_some(acc.peak_e_after),
            peak_abs_e_dot_after_collision_rad_s: after.then_some(acc.peak_ed_after),
            peak_collision_deviation_rad: compared.then_some(acc.position.peak),
            deviation_settling_time_s: if compared { acc.position.settling_s(period) } else { None },
            peak_velocity_deviation_rad_s: compared.then_some(acc.velocity.peak),
            velocity_deviation_settling_time_s: if compared { acc.velocity.settling_s(period) } else { None },
            velocity_deviation_first_below_s: if compared { acc.velocity.first_below.map(|i| i as f64 * period) } else { None },
            rms_terms_nm: has_torques.then(|| acc.terms.map(|t| t.value())),
            critic_w1_history: if has_weights { acc.w1_history } else { Vec::new() },
            rms_e_before_rad: acc.e_before.value(),
            rms_e_after_rad: after.then(|| acc.e_after.value()),
            peak_torque_nm: acc.peak_tau,
            rms_torque_nm: acc.tau.value(),
            chattering_index_nm_per_s: acc.tau_variation / duration.max(period),
            critic_weights_end: has_weights.then_some(acc.weights_end),
            critic_weight_drift_last_2s: has_weights.then_some(drift),
            hji_rms_first_s: has_hji.then(|| acc.hji_first.value()),
            hji_rms_last_s: has_hji.then(|| acc.hji_last.value()),
        }
    }
}

/// [`compute`] over records held in memory.
#[cfg(test)]
fn compute_records(
    records: &[TickRecord],
    schema: &RecordSchema,
    period: f64,
    collision_s: Option<f64>,
    collision_free: Option<&[TickRecord]>,
) -> Vec<JointMetrics> {
    let pairs = || records.iter().enumerate().map(|(k, r)| (r.clone(), collision_free.and_then(|c| c.get(k)).cloned()));
    compute(schema, period, collision_s, pairs(), pairs()).0
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) => format!("{x:.digits$e}"),
        None => "-".into(),
    }
}

/// The metrics as a markdown table.
pub fn metrics_table(m: &[JointMetrics], collision_s: Option<f64>) -> String {
    let mut s = String::new();
    if let Some(t) = collision_s {
        s.push_str(&format!("Collision at t = {t} s.\n\n"));
    }
    s.push_str("| joint | peak abs e after (rad) | peak abs e_dot after (rad/s) | peak deviation from collision-free (rad) | deviation settles (<10 % of peak) after (s) | RMS e before (rad) | RMS e after (rad) | peak torque (N m) | RMS torque (N m) | chattering (N m/s) | critic weights at end | weight drift last 2 s | HJI RMS first 1 s | HJI RMS last 1 s |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for j in m {
        let w = match j.critic_weights_end {
            Some(w) => format!("[{}]", w.iter().map(|w| format!("{w:.3e}")).collect::<Vec<_>>().join(", ")),
            None => "-".into(),
        };
        let e2 = |v: Option<f64>| v.map(|x| format!("{x:.2e}")).unwrap_or_else(|| "-".into());
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.3e} | {} | {:.4} | {:.4} | {:.3} | {} | {} | {} | {} |\n",
            j.name,
            fmt_opt(j.peak_abs_e_after_collision_rad, 3),
            fmt_opt(j.peak_abs_e_dot_after_collision_rad_s, 3),
            fmt_opt(j.peak_collision_deviation_rad, 3),
            match (j.peak_collision_deviation_rad, j.deviation_settling_time_s) {
                (None, _) => "-".into(),
                (Some(_), Some(t)) => format!("{t:.3}"),
                (Some(_), None) => "not within the run".into(),
            },
            j.rms_e_before_rad,
            fmt_opt(j.rms_e_after_rad, 3),
            j.peak_torque_nm,
            j.rms_torque_nm,
            j.chattering_index_nm_per_s,
            w,
            e2(j.critic_weight_drift_last_2s),
            e2(j.hji_rms_first_s),
            e2(j.hji_rms_last_s)
        ));
    }
    s.push_str("\n| joint | peak velocity deviation from collision-free (rad/s) | first below 10 % of peak after (s) | stays below 10 % after (s) | RMS u1 (N m) | RMS u2f (N m) | RMS u2h (N m) | RMS u3 (N m) |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for j in m {
        let t = |v: Option<f64>| match (j.peak_velocity_deviation_rad_s, v) {
            (None, _) => "-".to_string(),
            (Some(_), Some(t)) => format!("{t:.3}"),
            (Some(_), None) => "not within the run".to_string(),
        };
        let term = |k: usize| fmt_opt(j.rms_terms_nm.map(|r| r[k]), 3);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            j.name,
            fmt_opt(j.peak_velocity_deviation_rad_s, 3),
            t(j.velocity_deviation_first_below_s),
            t(j.velocity_deviation_settling_time_s),
            term(0),
            term(1),
            term(2),
            term(3)
        ));
    }
    if let Some(first) = m.first().filter(|j| !j.critic_w1_history.is_empty()) {
        let times: Vec<String> = first.critic_w1_history.iter().map(|(t, _)| format!("t = {t:.1} s")).collect();
        s.push_str(&format!("\n| joint: critic weight w_c1 at | {} |\n|---|{}\n", times.join(" | "), "---|".repeat(times.len())));
        for j in m {
            let w: Vec<String> = j.critic_w1_history.iter().map(|(_, w)| format!("{w:.3e}")).collect();
            s.push_str(&format!("| {} | {} |\n", j.name, w.join(" | ")));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrm_protocol::record::{TermValues, V1_TERMS};

    fn schema() -> RecordSchema {
        RecordSchema::new(vec!["j".into()], vec![V1_TERMS.iter().map(|s| s.to_string()).collect()])
    }

    /// 400 ticks at 10 ms, a collision at 1.0 s (tick 100): the run's position and velocity leave
    /// the collision-free run by 1 at the collision and return linearly by tick 200; the torque
    /// alternates +-1; w_c1 counts ticks; the HJI residual is 1 over the first second and 3 over
    /// the last.
    fn synthetic() -> (Vec<TickRecord>, Vec<TickRecord>) {
        let (mut run, mut free) = (Vec::new(), Vec::new());
        for k in 0..400u64 {
            let dev = if (100..200).contains(&k) { 1.0 - (k - 100) as f64 / 100.0 } else { 0.0 };
            let base = JointRecord {
                q: 0.5,
                q_des: if k < 100 { 0.4 } else { 0.2 },
                qd: -0.25,
                qd_des: 0.0,
                tau_applied: if k % 2 == 0 { 1.0 } else { -1.0 },
                terms: {
                    // In V1_TERMS order: u1 is 3, u3 6, hji_residual 10, wc1 11, wc5 15.
                    let mut t = TermValues::zeros(26);
                    let v = t.as_mut_slice();
                    v[3] = 2.0;
                    v[6] = -0.5;
                    v[10] = if k >= 300 { 3.0 } else { 1.0 };
                    v[11] = k as f64;
                    v[15] = if k >= 200 { 7.0 } else { 0.0 };
                    t
                },
                ..Default::default()
            };
            let t = k as f64 * 0.01;
            free.push(TickRecord { tick: k, t, joints: vec![base] });
            run.push(TickRecord { tick: k, t, joints: vec![JointRecord { q: base.q + dev, qd: base.qd - dev, ..base }] });
        }
        (run, free)
    }

    /// A controller that logs none of the paper's terms: the common metrics as for the paper's,
    /// the paper-term metrics absent (not zeros or NaN).
    #[test]
    fn a_controller_without_the_papers_terms_gets_no_paper_term_metrics() {
        let (run, free) = synthetic();
        let strip = |records: Vec<TickRecord>| -> Vec<TickRecord> {
            records
                .into_iter()
                .map(|mut r| {
                    for j in &mut r.joints {
                        j.terms = TermValues::zeros(2);
                    }
                    r
                })
                .collect()
        };
        let (run, free) = (strip(run), strip(free));
        let schema = RecordSchema::new(vec!["j".into()], vec![vec!["e".into(), "e_dot".into()]]);
        let m = &compute_records(&run, &schema, 0.01, Some(1.0), Some(&free))[0];
        assert_eq!((m.rms_terms_nm, m.critic_weights_end, m.critic_weight_drift_last_2s), (None, None, None));
        assert_eq!((m.hji_rms_first_s, m.hji_rms_last_s), (None, None));
        assert!(m.critic_w1_history.is_empty());
        assert!((m.peak_collision_deviation_rad.unwrap() - 1.0).abs() < 1e-12, "the common metrics stay");
        let table = metrics_table(std::slice::from_ref(m), Some(1.0));
        assert!(!table.contains("NaN") && !table.contains("w_c1 at"), "{table}");
    }

    #[test]
    fn the_streamed_metrics_have_the_values_of_a_known_run() {
        let (run, free) = synthetic();
        let m = &compute_records(&run, &schema(), 0.01, Some(1.0), Some(&free))[0];
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(m.peak_collision_deviation_rad.unwrap(), 1.0));
        // Above 10 % of the peak until tick 189 (deviation 0.11): it stays below from 0.90 s.
        assert!(close(m.deviation_settling_time_s.unwrap(), 0.90), "{:?}", m.deviation_settling_time_s);
        assert!(close(m.peak_velocity_deviation_rad_s.unwrap(), 1.0));
        assert!(close(m.velocity_deviation_first_below_s.unwrap(), 0.90));
        assert!(close(m.velocity_deviation_settling_time_s.unwrap(), 0.90));
        // e = 0.1 before, 0.3 plus the deviation after; e_dot = -0.25 minus the deviation.
        assert!(close(m.rms_e_before_rad, 0.1));
        assert!(close(m.peak_abs_e_after_collision_rad.unwrap(), 1.3));
        assert!(close(m.peak_abs_e_dot_after_collision_rad_s.unwrap(), 1.25));
        assert!(close(m.peak_torque_nm, 1.0) && close(m.rms_torque_nm, 1.0));
        // The torque changes by 2 at each of 399 steps over 3.99 s.
        assert!(close(m.chattering_index_nm_per_s, 200.0));
        assert_eq!(m.rms_terms_nm, Some([2.0, 0.0, 0.0, 0.5]));
        assert!(close(m.hji_rms_first_s.unwrap(), 1.0) && close(m.hji_rms_last_s.unwrap(), 3.0));
        // w_c1 at each tenth: ticks 39, 79, ..., 399.
        let expected: Vec<(f64, f64)> = (1..=10).map(|i| ((40 * i - 1) as f64 * 0.01, (40 * i - 1) as f64)).collect();
        assert_eq!(m.critic_w1_history.len(), 10);
        for (got, want) in m.critic_w1_history.iter().zip(&expected) {
            assert!(close(got.0, want.0) && close(got.1, want.1), "{got:?} vs {want:?}");
        }
        // Over the last 2 s (from tick 199) w_c1 moved by 200 and w_c5 by 7.
        assert!(close(m.critic_weight_drift_last_2s.unwrap(), 200.0));
        assert_eq!(m.critic_weights_end.unwrap()[4], 7.0);
    }

    #[test]
    fn a_deviation_that_never_settles_has_no_settling_time() {
        let (mut run, free) = synthetic();
        run.last_mut().unwrap().joints[0].q += 5.0;
        let m = &compute_records(&run, &schema(), 0.01, Some(1.0), Some(&free))[0];
        assert_eq!(m.peak_collision_deviation_rad, Some(5.0));
        assert_eq!(m.deviation_settling_time_s, None);
    }

    #[test]
    fn without_a_collision_or_a_reference_the_collision_metrics_are_absent() {
        let (run, free) = synthetic();
        let m = &compute_records(&run, &schema(), 0.01, None, Some(&free))[0];
        assert_eq!(m.peak_abs_e_after_collision_rad, None);
        assert_eq!(m.peak_collision_deviation_rad, None);
        let m = &compute_records(&run, &schema(), 0.01, Some(1.0), None)[0];
        assert!(m.peak_abs_e_after_collision_rad.is_some());
        assert_eq!(m.peak_collision_deviation_rad, None);
    }
}
