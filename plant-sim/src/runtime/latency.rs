//! The plant's latency histograms: per joint and per hop, plus the tick jitter.
//!
//! The plant is where every hop's timestamps meet: a command carries the measurement's
//! `plant_publish_ns` back with the agent's `agent_receive_ns` and `agent_send_ns`, and the
//! plant stamps its arrival. [`LatencyHistograms::record_command`] turns those four stamps into
//! the four hops of [`mrm_protocol::latency`]; [`LatencyHistograms::record_tick_start`] records
//! the realtime tick's lateness (cyclictest style). Recording is an index computation and an
//! increment: no allocation, no lock, safe in the tick loop.
//!
//! At the end, [`LatencyHistograms::report`] gives the percentiles (`latency.json`) and
//! [`LatencyHistograms::write_interval_log`] the raw histograms in HdrHistogram's interval-log
//! format (`latency.hlog`, readable by HdrHistogram's `HistogramLogProcessor` and
//! `HistogramLogAnalyzer` or this crate's `IntervalLogIterator`), so that runs can be merged
//! without losing the tails.

use std::io::Write;
use std::path::Path;

use hdrhistogram::Histogram;
use hdrhistogram::serialization::V2Serializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use mrm_protocol::JointCommand;
use mrm_protocol::latency::{HopPercentiles, JointLatency, LATENCY_REPORT_VERSION, LatencyReport, Percentiles};

/// Largest value a histogram holds, ns (10 s); larger samples are clamped to it.
pub const HISTOGRAM_MAX_NS: u64 = 10_000_000_000;
/// Significant decimal digits of every histogram.
pub const HISTOGRAM_SIGNIFICANT_DIGITS: u8 = 3;

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, HISTOGRAM_MAX_NS, HISTOGRAM_SIGNIFICANT_DIGITS).expect("valid histogram bounds")
}

/// The four hop histograms of one joint, ns.
#[derive(Clone, Debug)]
pub struct HopHistograms {
    /// Plant publish to plant receive.
    pub round_trip: Histogram<u64>,
    /// Plant publish to agent receive.
    pub plant_to_agent: Histogram<u64>,
    /// Agent receive to agent send.
    pub agent_compute: Histogram<u64>,
    /// Agent send to plant receive.
    pub agent_to_plant: Histogram<u64>,
}

impl HopHistograms {
    fn new() -> HopHistograms {
        HopHistograms {
            round_trip: histogram(),
            plant_to_agent: histogram(),
            agent_compute: histogram(),
            agent_to_plant: histogram(),
        }
    }

    fn add(&mut self, other: &HopHistograms) {
        // Same bounds everywhere: addition cannot fail.
        let _ = self.round_trip.add(&other.round_trip);
        let _ = self.plant_to_agent.add(&other.plant_to_agent);
        let _ = self.agent_compute.add(&other.agent_compute);
        let _ = self.agent_to_plant.add(&other.agent_to_plant);
    }

    fn percentiles(&self) -> HopPercentiles {
        HopPercentiles {
            round_trip: percentiles(&self.round_trip),
            plant_to_agent: percentiles(&self.plant_to_agent),
            agent_compute: percentiles(&self.agent_compute),
            agent_to_plant: percentiles(&self.agent_to_plant),
        }
    }

    fn named(&self) -> [(&'static str, &Histogram<u64>); 4] {
        [
            ("round_trip", &self.round_trip),
            ("plant_to_agent", &self.plant_to_agent),
            ("agent_compute", &self.agent_compute),
            ("agent_to_plant", &self.agent_to_plant),
        ]
    }
}

/// The percentiles of a histogram of nanoseconds, in microseconds.
pub fn percentiles(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    let us = |ns: u64| ns as f64 / 1e3;
    Percentiles {
        count: h.len(),
        min_us: us(h.min()),
        p50_us: us(h.value_at_quantile(0.50)),
        p90_us: us(h.value_at_quantile(0.90)),
        p99_us: us(h.value_at_quantile(0.99)),
        p99_9_us: us(h.value_at_quantile(0.999)),
        p99_99_us: us(h.value_at_quantile(0.9999)),
        max_us: us(h.max()),
        mean_us: h.mean() / 1e3,
    }
}

/// Latency histograms of a run.
#[derive(Clone, Debug)]
pub struct LatencyHistograms {
    enabled: bool,
    period_ns: u64,
    joints: Vec<HopHistograms>,
    over_period: Vec<u64>,
    tick_jitter: Histogram<u64>,
    tick_jitter_recorded: bool,
    /// Realtime tick phases, in [`TickPhase`] order.
    phases: [Histogram<u64>; 3],
    /// The fault window the ticks are in: (fault index, faulted joint); see [`Self::set_window`].
    window: Option<(usize, usize)>,
    /// Per fault window, and outside every window: tick jitter and the other joints' round trip.
    windows: Vec<WindowHistograms>,
    baseline: WindowHistograms,
    /// Realtime: the current interval (see [`Self::with_intervals`]) and the closed ones.
    interval: Option<Interval>,
}

/// The interval being recorded and those closed (percentiles only: memory grows by one small
/// record per interval, not by histograms).
#[derive(Clone, Debug)]
struct Interval {
    ticks: u64,
    start_tick: u64,
    misses_at_start: u64,
    current: WindowHistograms,
    closed: Vec<mrm_protocol::latency::IntervalLatency>,
}

/// Tick jitter and round trip over a set of ticks (a fault's window, or the rest of the run).
#[derive(Clone, Debug)]
struct WindowHistograms {
    tick_jitter: Histogram<u64>,
    /// Every joint's round trip but the faulted one's.
    round_trip: Histogram<u64>,
}

impl WindowHistograms {
    fn new() -> WindowHistograms {
        WindowHistograms { tick_jitter: histogram(), round_trip: histogram() }
    }

    fn report(&self) -> mrm_protocol::latency::WindowLatency {
        mrm_protocol::latency::WindowLatency {
            tick_jitter: percentiles(&self.tick_jitter),
            round_trip: percentiles(&self.round_trip),
        }
    }
}

/// A phase of the realtime plant tick ([`mrm_protocol::latency::TickPhases`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TickPhase {
    /// Drain, apply, physics step, record.
    Step = 0,
    /// Publish the measurements and wake the agents.
    Publish = 1,
    /// Wait for the answers.
    Collect = 2,
}

impl LatencyHistograms {
    /// Histograms for `joints` joints at control period `period_s`; `enabled = false` (timestamps
    /// off) records nothing.
    pub fn new(joints: usize, period_s: f64, enabled: bool) -> LatencyHistograms {
        LatencyHistograms {
            enabled,
            period_ns: (period_s * 1e9).round() as u64,
            joints: (0..joints).map(|_| HopHistograms::new()).collect(),
            over_period: vec![0; joints],
            tick_jitter: histogram(),
            tick_jitter_recorded: false,
            phases: [histogram(), histogram(), histogram()],
            window: None,
            windows: Vec::new(),
            baseline: WindowHistograms::new(),
            interval: None,
        }
    }

    /// Also keeps the tick jitter, round trip and deadline misses per interval of
    /// `interval_ticks` ticks (0: no intervals); the loop closes them ([`Self::close_interval`]).
    pub fn with_intervals(mut self, interval_ticks: u64) -> LatencyHistograms {
        self.interval = (interval_ticks > 0).then(|| Interval {
            ticks: interval_ticks,
            start_tick: 0,
            misses_at_start: 0,
            current: WindowHistograms::new(),
            closed: Vec::new(),
        });
        self
    }

    /// Whether tick `k` ends the current interval (`k` a multiple of its length).
    #[inline]
    pub fn interval_ends_at(&self, k: u64) -> bool {
        self.interval.as_ref().is_some_and(|i| k > i.start_tick && (k - i.start_tick) >= i.ticks)
    }

    /// Closes the current interval at tick `k` (first tick after it), with the run's total
    /// deadline misses so far; starts the next. Once per interval, off the per-tick path.
    pub fn close_interval(&mut self, k: u64, total_misses: u64) {
        let Some(i) = self.interval.as_mut() else { return };
        if k <= i.start_tick {
            return;
        }
        i.closed.push(mrm_protocol::latency::IntervalLatency {
            start_tick: i.start_tick,
            end_tick: k,
            deadline_misses: total_misses.saturating_sub(i.misses_at_start),
            tick_jitter: percentiles(&i.current.tick_jitter),
            round_trip: percentiles(&i.current.round_trip),
        });
        i.current.tick_jitter.reset();
        i.current.round_trip.reset();
        i.start_tick = k;
        i.misses_at_start = total_misses;
    }

    /// Also keeps the tick jitter and the round trip per fault window (`faults` windows) and
    /// outside them, for the collateral damage of each fault.
    pub fn with_fault_windows(mut self, faults: usize) -> LatencyHistograms {
        self.windows = (0..faults).map(|_| WindowHistograms::new()).collect();
        self
    }

    /// The ticks from now on are in the window of fault `i` on joint `joint` (`None`: outside
    /// every window).
    #[inline]
    pub fn set_window(&mut self, window: Option<(usize, usize)>) {
        self.window = window;
    }

    fn window_mut(&mut self) -> &mut WindowHistograms {
        match self.window {
            Some((i, _)) if i < self.windows.len() => &mut self.windows[i],
            _ => &mut self.baseline,
        }
    }

    /// Whether hops are recorded.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// Records the hops of `cmd` (joint `j`), which arrived at `plant_receive_ns`. Commands
    /// without timestamps (ready messages, timestamps off) are ignored.
    #[inline]
    pub fn record_command(&mut self, j: usize, cmd: &JointCommand, plant_receive_ns: u64) {
        if !self.enabled || cmd.plant_publish_ns == 0 || cmd.agent_receive_ns == 0 || cmd.agent_send_ns == 0 {
            return;
        }
        let Some(h) = self.joints.get_mut(j) else { return };
        let round_trip = plant_receive_ns.saturating_sub(cmd.plant_publish_ns);
        h.round_trip.saturating_record(round_trip.max(1));
        h.plant_to_agent.saturating_record(cmd.agent_receive_ns.saturating_sub(cmd.plant_publish_ns).max(1));
        h.agent_compute.saturating_record(cmd.agent_send_ns.saturating_sub(cmd.agent_receive_ns).max(1));
        h.agent_to_plant.saturating_record(plant_receive_ns.saturating_sub(cmd.agent_send_ns).max(1));
        if round_trip > self.period_ns {
            self.over_period[j] += 1;
        }
        if self.window.is_none_or(|(_, faulted)| faulted != j) {
            self.window_mut().round_trip.saturating_record(round_trip.max(1));
        }
        if let Some(i) = self.interval.as_mut() {
            i.current.round_trip.saturating_record(round_trip.max(1));
        }
    }

    /// Records a realtime tick that was scheduled at `scheduled_ns` and started at `started_ns`.
    #[inline]
    pub fn record_tick_start(&mut self, scheduled_ns: u64, started_ns: u64) {
        if !self.enabled {
            return;
        }
        self.tick_jitter_recorded = true;
        let late = started_ns.saturating_sub(scheduled_ns).max(1);
        self.tick_jitter.saturating_record(late);
        self.window_mut().tick_jitter.saturating_record(late);
        if let Some(i) = self.interval.as_mut() {
            i.current.tick_jitter.saturating_record(late);
        }
    }

    /// Records that `phase` of a realtime tick took `ns`.
    #[inline]
    pub fn record_phase(&mut self, phase: TickPhase, ns: u64) {
        if self.enabled {
            self.phases[phase as usize].saturating_record(ns.max(1));
        }
    }

    /// The hop histograms of joint `j`.
    pub fn joint(&self, j: usize) -> Option<&HopHistograms> {
        self.joints.get(j)
    }

    fn merged(&self) -> HopHistograms {
        let mut all = HopHistograms::new();
        for h in &self.joints {
            all.add(h);
        }
        all
    }

    /// The report of the run. `deadline_misses` is per joint (realtime) or `None` (lockstep).
    pub fn report(&self, run: ReportContext<'_>) -> LatencyReport {
        let all = self.merged();
        let per_joint = self
            .joints
            .iter()
            .enumerate()
            .map(|(j, h)| JointLatency {
                joint: j,
                name: run.joint_names.get(j).cloned().unwrap_or_default(),
                hops: h.percentiles(),
                deadline_misses: run.deadline_misses.map(|d| d.get(j).copied().unwrap_or(0)),
                round_trip_over_period: self.over_period[j],
            })
            .collect();
        let deadline_misses = run.deadline_misses.map(|d| d.iter().sum::<u64>());
        let slots = run.ticks * self.joints.len() as u64;
        let round_trip_cdf = if all.round_trip.is_empty() {
            Vec::new()
        } else {
            all.round_trip.iter_quantiles(16).map(|v| [v.value_iterated_to() as f64 / 1e3, v.quantile_iterated_to()]).collect()
        };
        LatencyReport {
            version: LATENCY_REPORT_VERSION,
            mode: run.mode,
            wait: run.wait,
            control_rate_hz: 1e9 / self.period_ns.max(1) as f64,
            timestamps: self.enabled,
            bare_transport: run.bare_transport,
            ticks: run.ticks,
            joints: self.joints.len(),
            all_joints: all.percentiles(),
            per_joint,
            tick_jitter: self.tick_jitter_recorded.then(|| percentiles(&self.tick_jitter)),
            tick_phases: self.tick_jitter_recorded.then(|| mrm_protocol::latency::TickPhases {
                step: percentiles(&self.phases[TickPhase::Step as usize]),
                publish: percentiles(&self.phases[TickPhase::Publish as usize]),
                collect: percentiles(&self.phases[TickPhase::Collect as usize]),
            }),
            collateral: (self.tick_jitter_recorded && !self.windows.is_empty()).then(|| {
                mrm_protocol::latency::CollateralLatency {
                    outside_faults: self.baseline.report(),
                    fault_windows: self.windows.iter().map(WindowHistograms::report).collect(),
                }
            }),
            intervals: self.interval.as_ref().map(|i| i.closed.clone()).unwrap_or_default(),
            deadline_misses,
            deadline_miss_fraction: deadline_misses.map(|m| if slots == 0 { 0.0 } else { m as f64 / slots as f64 }),
            cpu_steal_percent: run.cpu_steal_percent,
            round_trip_cdf,
        }
    }

    /// Writes every histogram to `path` in HdrHistogram's interval-log format (values in ns;
    /// tags `joint<j>.<hop>` and `tick_jitter`).
    pub fn write_interval_log(&self, path: &Path, duration_s: f64) -> std::io::Result<()> {
        let mut buf = Vec::new();
        let mut serializer = V2Serializer::new();
        {
            let mut log = IntervalLogWriterBuilder::new()
                .add_comment("mrm latency histograms: values in ns; tags joint<j>.<hop> and tick_jitter")
                .with_max_value_divisor(1e3)
                .begin_log_with(&mut buf, &mut serializer)?;
            let duration = std::time::Duration::from_secs_f64(duration_s.max(0.0));
            let err =
                |e: hdrhistogram::serialization::interval_log::IntervalLogWriterError<_>| std::io::Error::other(format!("{e:?}"));
            for (j, h) in self.joints.iter().enumerate() {
                for (hop, hist) in h.named() {
                    let tag = format!("joint{j}.{hop}");
                    log.write_histogram(hist, std::time::Duration::ZERO, duration, Tag::new(&tag)).map_err(err)?;
                }
            }
            if self.tick_jitter_recorded {
                log.write_histogram(&self.tick_jitter, std::time::Duration::ZERO, duration, Tag::new("tick_jitter"))
                    .map_err(err)?;
                for (name, h) in ["tick_phase.step", "tick_phase.publish", "tick_phase.collect"].iter().zip(&self.phases) {
                    log.write_histogram(h, std::time::Duration::ZERO, duration, Tag::new(name)).map_err(err)?;
                }
            }
        }
        let tmp = path.with_extension("tmp");
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(&buf)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    }
}

/// What [`LatencyHistograms::report`] needs to know about the run.
#[derive(Clone, Copy, Debug)]
pub struct ReportContext<'a> {
    /// The time domain.
    pub mode: mrm_protocol::RunMode,
    /// The wait strategy.
    pub wait: mrm_protocol::wait::WaitStrategy,
    /// Ticks run.
    pub ticks: u64,
    /// Joint names.
    pub joint_names: &'a [String],
    /// Realtime per-joint deadline misses; `None` in lockstep.
    pub deadline_misses: Option<&'a [u64]>,
    /// Bare transport run.
    pub bare_transport: bool,
    /// CPU time stolen by the hypervisor during the tick loop, %.
    pub cpu_steal_percent: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(publish: u64, receive: u64, send: u64) -> JointCommand {
        JointCommand { plant_publish_ns: publish, agent_receive_ns: receive, agent_send_ns: send, ..Default::default() }
    }

    #[test]
    fn hops_add_up_to_the_round_trip() {
        let mut h = LatencyHistograms::new(1, 1e-3, true);
        h.record_command(0, &cmd(1_000, 11_000, 12_000), 20_000);
        let r = h.report(ReportContext {
            mode: mrm_protocol::RunMode::Lockstep,
            wait: mrm_protocol::wait::WaitStrategy::Block,
            ticks: 1,
            joint_names: &["a".into()],
            deadline_misses: None,
            bare_transport: false,
            cpu_steal_percent: None,
        });
        let j = &r.per_joint[0].hops;
        assert_eq!(j.round_trip.count, 1);
        // 3 significant digits: each value is within 0.1 %.
        assert!((j.round_trip.p50_us - 19.0).abs() < 0.02, "{:?}", j.round_trip);
        assert!((j.plant_to_agent.p50_us - 10.0).abs() < 0.01);
        assert!((j.agent_compute.p50_us - 1.0).abs() < 0.001);
        assert!((j.agent_to_plant.p50_us - 8.0).abs() < 0.01);
        assert_eq!(r.per_joint[0].round_trip_over_period, 0);
        assert!(r.tick_jitter.is_none());
    }

    #[test]
    fn commands_without_timestamps_and_disabled_histograms_record_nothing() {
        let mut h = LatencyHistograms::new(2, 1e-3, true);
        h.record_command(0, &cmd(0, 5, 6), 10);
        h.record_command(1, &cmd(5, 0, 6), 10);
        assert!(h.joint(0).unwrap().round_trip.is_empty() && h.joint(1).unwrap().round_trip.is_empty());
        let mut off = LatencyHistograms::new(1, 1e-3, false);
        off.record_command(0, &cmd(1, 2, 3), 4);
        off.record_tick_start(1, 2);
        assert!(off.joint(0).unwrap().round_trip.is_empty());
    }

    /// Intervals of 3 ticks over 7: [0, 3), [3, 6) and the last [6, 7); each holds its own
    /// samples and the misses since the previous one.
    #[test]
    fn each_interval_reports_its_own_ticks_and_misses() {
        let mut h = LatencyHistograms::new(1, 1e-3, true).with_intervals(3);
        let mut misses = 0;
        for k in 0..7u64 {
            if h.interval_ends_at(k) {
                h.close_interval(k, misses);
            }
            // Round trip (k + 1) * 10 us; a miss at ticks 1, 4 and 5.
            h.record_command(0, &cmd(1, 2, 3), 1 + (k + 1) * 10_000);
            h.record_tick_start(0, 1000 * (k + 1));
            misses += u64::from([1, 4, 5].contains(&k));
        }
        assert!(!h.interval_ends_at(7));
        h.close_interval(7, misses);
        let r = h.report(ReportContext {
            mode: mrm_protocol::RunMode::Realtime,
            wait: mrm_protocol::wait::WaitStrategy::Block,
            ticks: 7,
            joint_names: &["a".into()],
            deadline_misses: Some(&[misses]),
            bare_transport: false,
            cpu_steal_percent: None,
        });
        let spans: Vec<(u64, u64, u64, u64)> =
            r.intervals.iter().map(|i| (i.start_tick, i.end_tick, i.deadline_misses, i.round_trip.count)).collect();
        assert_eq!(spans, vec![(0, 3, 1, 3), (3, 6, 2, 3), (6, 7, 0, 1)]);
        assert!((r.intervals[1].round_trip.max_us - 60.0).abs() < 0.1, "{:?}", r.intervals[1].round_trip);
        assert!((r.intervals[2].tick_jitter.min_us - 7.0).abs() < 0.01);
        // Without intervals: none reported.
        let plain = LatencyHistograms::new(1, 1e-3, true);
        assert!(!plain.interval_ends_at(1000));
    }

    #[test]
    fn round_trips_longer_than_the_period_are_counted() {
        let mut h = LatencyHistograms::new(1, 1e-3, true);
        h.record_command(0, &cmd(1, 2, 3), 2_000_000);
        h.record_command(0, &cmd(1, 2, 3), 500_000);
        let r = h.report(ReportContext {
            mode: mrm_protocol::RunMode::Realtime,
            wait: mrm_protocol::wait::WaitStrategy::Block,
            ticks: 2,
            joint_names: &[],
            deadline_misses: Some(&[1]),
            bare_transport: false,
            cpu_steal_percent: None,
        });
        assert_eq!(r.per_joint[0].round_trip_over_period, 1);
        assert_eq!(r.deadline_misses, Some(1));
        assert_eq!(r.deadline_miss_fraction, Some(0.5));
    }

    #[test]
    fn the_interval_log_holds_every_histogram() {
        let mut h = LatencyHistograms::new(2, 1e-3, true);
        h.record_command(1, &cmd(1_000, 2_000, 3_000), 9_000);
        h.record_tick_start(100, 5_100);
        let dir = std::env::temp_dir().join(format!("mrm-hlog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = mrm_protocol::layout::latency_hlog(&dir);
        h.write_interval_log(&p, 1.0).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let tags: Vec<String> = hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&bytes)
            .filter_map(|e| match e {
                Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(i)) => i.tag().map(|t| t.as_str().to_string()),
                _ => None,
            })
            .collect();
        // 2 joints x 4 hops, the tick jitter and the three tick phases.
        assert_eq!(tags.len(), 12, "{tags:?}");
        assert!(tags.contains(&"joint1.round_trip".to_string()) && tags.contains(&"tick_jitter".to_string()));
        assert!(tags.contains(&"tick_phase.collect".to_string()));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
