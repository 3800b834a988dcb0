//! The bare zenoh round trip to a host daemon: the baseline of `mrm bench latency --transport
//! zenoh`. This process listens on the run's endpoint as a supervisor would, waits for the
//! daemon's hello, and sends 64-byte pings paced at the rate (or back to back); the daemon
//! echoes each from zenoh's receive thread. Same link, same session settings, same express
//! publishers as a remote joint's messages, nothing else on the path.

use std::time::{Duration, Instant};

use mrm_protocol::clock;
use mrm_protocol::latency::Percentiles;
use zenoh::Wait;

use super::session::{self, Role, declare_error};
use super::{RemoteError, ping_key, pong_key, report_key};

/// Why the round trip could not be measured.
#[derive(Debug, thiserror::Error)]
pub enum PingError {
    /// zenoh failed.
    #[error(transparent)]
    Zenoh(#[from] RemoteError),
    /// The daemon did not say hello in time.
    #[error("host `{host}` did not connect to {endpoint} within {after_s} s")]
    NoHost {
        /// The host.
        host: String,
        /// The endpoint.
        endpoint: String,
        /// Waited, s.
        after_s: f64,
    },
    /// Pings were lost (no answer within 100 ms).
    #[error("host `{host}`: {lost} of {sent} pings got no answer within 100 ms")]
    Lost {
        /// The host.
        host: String,
        /// Unanswered.
        lost: usize,
        /// Sent.
        sent: usize,
    },
}

/// `samples` round trips to `host`'s daemon at `rate_hz` (`None`: back to back), after 200
/// unrecorded ones; percentiles in us.
pub fn bare_round_trip(
    endpoint: &str,
    host: &str,
    credentials: &session::Credentials,
    rate_hz: Option<f64>,
    samples: usize,
) -> Result<Percentiles, PingError> {
    let plan = session::AccessPlan { run_id: None, hosts: vec![(host.to_string(), Some(Vec::new()))] };
    let s = session::open(Role::Listen, endpoint, credentials, Some(&plan))?;
    let hellos = s.declare_subscriber(report_key(host)).wait().map_err(declare_error("report subscriber"))?;
    let start = Instant::now();
    let timeout = Duration::from_secs(15);
    while hellos.recv_timeout(Duration::from_millis(100)).ok().flatten().is_none() {
        if start.elapsed() > timeout {
            return Err(PingError::NoHost { host: host.into(), endpoint: endpoint.into(), after_s: timeout.as_secs_f64() });
        }
    }
    let ping = s
        .declare_publisher(ping_key(host))
        .express(true)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(declare_error("ping publisher"))?;
    let pong = s.declare_subscriber(pong_key(host)).wait().map_err(declare_error("pong subscriber"))?;
    // Let the subscriptions reach the daemon.
    std::thread::sleep(Duration::from_millis(200));
    let warmup = 200;
    let period_ns = rate_hz.map(|r| (1e9 / r) as u64);
    let mut next = clock::monotonic_ns();
    let mut rtts = Vec::with_capacity(samples);
    let mut lost = 0;
    for i in 0..warmup + samples {
        if let Some(p) = period_ns {
            next += p;
            clock::sleep_until_ns(next);
        }
        let sent = clock::monotonic_ns();
        let _ = ping.put(&sent.to_le_bytes()[..]).wait();
        loop {
            match pong.recv_timeout(Duration::from_millis(100)) {
                Ok(Some(sample)) => {
                    let bytes = sample.payload().to_bytes();
                    if bytes.len() == 8 && u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) == sent {
                        if i >= warmup {
                            rtts.push((clock::monotonic_ns() - sent) as f64 / 1e3);
                        }
                        break;
                    }
                }
                _ => {
                    lost += 1;
                    if lost > 20 && rtts.is_empty() {
                        return Err(PingError::Lost { host: host.into(), lost, sent: i + 1 });
                    }
                    break;
                }
            }
        }
    }
    if lost > samples / 100 {
        return Err(PingError::Lost { host: host.into(), lost, sent: warmup + samples });
    }
    Ok(percentiles(&mut rtts))
}

/// Percentiles of samples (sorted in place).
pub fn percentiles(v: &mut [f64]) -> Percentiles {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return Percentiles::default();
    }
    let q = |f: f64| v[(((v.len() - 1) as f64) * f).round() as usize];
    Percentiles {
        count: v.len() as u64,
        min_us: v[0],
        p50_us: q(0.5),
        p90_us: q(0.9),
        p99_us: q(0.99),
        p99_9_us: q(0.999),
        p99_99_us: q(0.9999),
        max_us: v[v.len() - 1],
        mean_us: v.iter().sum::<f64>() / v.len() as f64,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn percentiles_of_one_to_a_thousand() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let p = super::percentiles(&mut v);
        assert_eq!((p.count, p.min_us, p.p50_us, p.p99_us, p.max_us), (1000, 1.0, 501.0, 990.0, 1000.0));
        assert_eq!(p.mean_us, 500.5);
    }
}
