//! `mrm run ... --view [ADDR:PORT]`: the viewer's channels served live over the Foxglove
//! WebSocket protocol (the SDK's server, subprotocols `foxglove.sdk.v1` and `v1.1`, and the
//! protocol's older name `foxglove.websocket.v1` through [`super::compat`]) while the run goes.
//!
//! The control loop never sees the viewer: a thread of the supervisor follows the run log as the
//! plant writes it (as `[record] csv = "beside"` does) and publishes every `stride`-th tick
//! (`--view-rate`, default 100 Hz of simulated time) and the events as `events.jsonl` grows. The
//! thread and the server's runtime run under `SCHED_IDLE`; the SDK drops the oldest queued
//! messages of a client that does not read (a slow or absent client costs nothing but its own
//! samples). The server binds before the run starts, so a port in use is an error before any
//! process is spawned; it listens on loopback unless an address is given, and a non-loopback
//! address needs `--view-public` (the protocol has no authentication).
//!
//! Live samples are decimated, so a viewer sees every `stride`-th record, and at most twice the
//! view rate per second of wall time (a lockstep run faster than real time is shown at about
//! the view rate of the wall clock; a realtime one keeps every `stride`-th record); the file
//! export (`mrm export --format mcap`) has every tick.

use std::io::BufRead;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use foxglove::{Context, WebSocketServerHandle};
use mrm_protocol::events::EventRecord;
use mrm_protocol::record::LogReader;
use plant_sim::runtime::PlantRunSpec;

use super::channels::{ViewerChannels, decimation};

/// Default address of `--view`.
pub const DEFAULT_VIEW_ADDR: &str = "127.0.0.1:8765";

/// What `--view` asks for.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// Where to listen.
    pub addr: SocketAddr,
    /// Rate of every channel, Hz of simulated time.
    pub rate_hz: f64,
    /// A non-loopback address was asked for explicitly (`--view-public`).
    pub public: bool,
}

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum ViewStartError {
    /// A non-loopback address without `--view-public`.
    #[error(
        "--view {addr}: not a loopback address; the Foxglove WebSocket protocol has no authentication, so anyone who reaches the port sees the run. Add --view-public to serve it there anyway, or use 127.0.0.1"
    )]
    NotLoopback {
        /// The address asked for.
        addr: SocketAddr,
    },
    /// The server could not listen (a port in use).
    #[error("--view {addr}: cannot listen: {message}")]
    Listen {
        /// The address asked for.
        addr: SocketAddr,
        /// Why.
        message: String,
    },
}

/// The live view of one run (see the module docs).
pub struct LiveView {
    ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    rate_hz: f64,
    done: Arc<AtomicBool>,
    feeder: Option<JoinHandle<()>>,
    addr: SocketAddr,
}

impl LiveView {
    /// Starts the server (nothing is published until [`LiveView::follow`]).
    pub fn start(opts: &ViewOptions) -> Result<LiveView, ViewStartError> {
        if !opts.addr.ip().is_loopback() && !opts.public {
            return Err(ViewStartError::NotLoopback { addr: opts.addr });
        }
        let listen_err = |message: String| ViewStartError::Listen { addr: opts.addr, message };
        // One worker thread, at idle priority: the viewer takes what the control loop leaves.
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("mrm-view")
            .on_thread_start(crate::run::idle_priority)
            .enable_all()
            .build()
            .map_err(|e| listen_err(e.to_string()))?;
        // The view's own listener (a port in use fails here), in front of the SDK's server on
        // a loopback port of its own (super::compat: viewers that use the protocol's older name).
        let front = std::net::TcpListener::bind(opts.addr).map_err(|e| listen_err(e.to_string()))?;
        front.set_nonblocking(true).map_err(|e| listen_err(e.to_string()))?;
        let addr = front.local_addr().map_err(|e| listen_err(e.to_string()))?;
        let ctx = Context::new();
        let server = ctx
            .websocket_server()
            .name("mrm")
            .bind("127.0.0.1", 0)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| listen_err(e.to_string()))?;
        let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let front = {
            let _entered = runtime.enter();
            tokio::net::TcpListener::from_std(front).map_err(|e| listen_err(e.to_string()))?
        };
        runtime.spawn(super::compat::serve(front, inner));
        Ok(LiveView {
            ctx,
            server: Some(server),
            runtime: Some(runtime),
            rate_hz: opts.rate_hz,
            done: Arc::new(AtomicBool::new(false)),
            feeder: None,
            addr,
        })
    }

    /// The address the server listens on (the port chosen when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Starts following the run: its log `log` (which may not exist yet) and `events.jsonl` of
    /// `dir`.
    pub fn follow(&mut self, spec: &PlantRunSpec, log: &Path, dir: &Path) {
        let (ctx, done, spec, log) = (self.ctx.clone(), self.done.clone(), spec.clone(), log.to_path_buf());
        let events = mrm_protocol::layout::events(dir);
        let stride = decimation(self.rate_hz, spec.plant.control_period_s);
        let budget = WallBudget::new(2.0 * self.rate_hz);
        self.feeder = std::thread::Builder::new()
            .name("mrm-view-feed".into())
            .spawn(move || {
                crate::run::idle_priority();
                if let Err(e) = feed(&ctx, &spec, &log, &events, (stride, budget), done) {
                    tracing::warn!("live view: {e}");
                }
            })
            .ok();
    }

    /// Publishes what is left of the log, then stops the server.
    pub fn finish(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.done.store(true, Ordering::Release);
        if let Some(h) = self.feeder.take() {
            let _ = h.join();
        }
        if let Some(server) = self.server.take() {
            drop(server.stop());
        }
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The lines of `events.jsonl` written since the last call (a line without its newline yet is
/// kept for the next call).
struct EventTail {
    path: PathBuf,
    reader: Option<std::io::BufReader<std::fs::File>>,
    partial: String,
    last_time_ns: u64,
}

impl EventTail {
    fn poll(&mut self, channels: &mut ViewerChannels, period_s: f64) {
        if self.reader.is_none() {
            self.reader = std::fs::File::open(&self.path).ok().map(std::io::BufReader::new);
        }
        let Some(reader) = self.reader.as_mut() else { return };
        loop {
            match reader.read_line(&mut self.partial) {
                Ok(0) | Err(_) => return,
                Ok(_) if !self.partial.ends_with('\n') => return,
                Ok(_) => {
                    let line = std::mem::take(&mut self.partial);
                    let line = line.trim_end();
                    if let Ok(event) = serde_json::from_str::<EventRecord>(line) {
                        if let Some(tick) = event.tick {
                            self.last_time_ns = (tick as f64 * period_s * 1e9).round() as u64;
                        }
                        channels.publish_event(&event, line, self.last_time_ns);
                    }
                }
            }
        }
    }
}

/// A token bucket over wall time: `rate` samples per second, up to a second's worth at once. The
/// log arrives in bursts (the plant writes it in blocks, the feeder polls it), so a gap between
/// two samples says nothing; what is counted is samples against the wall time they took.
struct WallBudget {
    rate: f64,
    tokens: f64,
    last: Option<std::time::Instant>,
}

impl WallBudget {
    fn new(rate: f64) -> WallBudget {
        WallBudget { rate, tokens: rate.max(1.0), last: None }
    }

    /// Whether a sample may go at `now` (and takes its token).
    fn take(&mut self, now: std::time::Instant) -> bool {
        if let Some(last) = self.last {
            self.tokens = (self.tokens + now.duration_since(last).as_secs_f64() * self.rate).min(self.rate.max(1.0));
        }
        self.last = Some(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

fn feed(
    ctx: &Arc<Context>,
    spec: &PlantRunSpec,
    log: &Path,
    events: &Path,
    (stride, mut budget): (u64, WallBudget),
    done: Arc<AtomicBool>,
) -> Result<(), String> {
    let Some(reader) = LogReader::follow(log, done) else { return Ok(()) };
    let mut reader = reader.map_err(|e| format!("{}: {e}", log.display()))?;
    let joints: Vec<usize> = (0..spec.joint_names.len()).collect();
    let mut channels =
        ViewerChannels::new(ctx, &spec.plant, &spec.joint_names, reader.schema(), &joints).map_err(|e| e.to_string())?;
    let mut tail = EventTail { path: events.to_path_buf(), reader: None, partial: String::new(), last_time_ns: 0 };
    let period = spec.plant.control_period_s;
    let mut samples = 0u64;
    for rec in reader.by_ref() {
        let rec = rec.map_err(|e| format!("{}: {e}", log.display()))?;
        if !rec.tick.is_multiple_of(stride) {
            continue;
        }
        // At most twice the view rate per second of wall time: a lockstep run going 17x faster
        // than real time sent 17x the samples a screen can show, and its viewer's work slowed
        // six_dof's loop by a fifth on two cores (docs/benchmarks.md, "A live view").
        if !budget.take(std::time::Instant::now()) {
            continue;
        }
        let time = (rec.t * 1e9).round().max(0.0) as u64;
        // Again every 100 samples: a client that joins later gets the robot too (the protocol
        // has no latched messages).
        if samples.is_multiple_of(100) {
            channels.publish_description(time);
        }
        samples += 1;
        channels.publish_joints(&rec, time);
        channels.publish_arm(&rec, time);
        tail.poll(&mut channels, period);
    }
    tail.poll(&mut channels, period);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::WallBudget;
    use std::time::{Duration, Instant};

    /// Samples that come in bursts at the pace of the wall clock (a realtime run read in blocks)
    /// all go; five times as many in the same wall time (a lockstep run faster than real time)
    /// are cut to the budget.
    #[test]
    fn the_wall_budget_passes_a_realtime_pace_and_cuts_a_faster_one() {
        let t0 = Instant::now();
        let mut realtime = WallBudget::new(200.0);
        let mut fast = WallBudget::new(200.0);
        let (mut sent_realtime, mut sent_fast) = (0, 0);
        // 10 s; every 100 ms a burst: 10 samples of a 100 Hz view, or 50 from a run 5x faster.
        for k in 1..=100u64 {
            let now = t0 + Duration::from_millis(100 * k);
            sent_realtime += (0..10).filter(|_| realtime.take(now)).count();
            sent_fast += (0..50).filter(|_| fast.take(now)).count();
        }
        assert_eq!(sent_realtime, 1000, "every sample of a run at the wall clock's pace");
        // 200 at the start (a second's worth) and 200 per second after: about 2200 of 5000.
        assert!((2100..=2300).contains(&sent_fast), "{sent_fast}");
    }
}
