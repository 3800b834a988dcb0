//! How a process waits for its next message, and clean termination on SIGINT/SIGTERM.
//!
//! - `block`: sleep in the iceoryx2 listener (`timed_wait`, a Unix datagram socket under the
//!   hood): no CPU while idle, ~30 us wake-up on this VM kind.
//! - `yield`: poll with `sched_yield` between polls: lowest latency back to back, burns a core,
//!   and collapses when processes outnumber cores.
//! - `spin_then_block` (default): poll with `sched_yield` for `spin_us`, then block. Matches
//!   `yield` when messages come back to back and falls back to blocking latency when paced.
//!
//! Every wait is bounded (`timeout`) and returns control regularly (`slice`) so the caller can
//! check for shutdown: iceoryx2 installs its own signal handler only lazily, so a process that
//! blocks forever would die on SIGTERM without cleanup.

use std::sync::atomic::{AtomicBool, Ordering};
#[cfg(feature = "ipc")]
use std::time::{Duration, Instant};

#[cfg(feature = "ipc")]
use iceoryx2::port::listener::Listener;
#[cfg(feature = "ipc")]
use iceoryx2::prelude::ipc;
use serde::{Deserialize, Serialize};

/// The wait strategy of a process.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum), value(rename_all = "snake_case"))]
pub enum WaitStrategy {
    /// Block in the listener.
    Block,
    /// Poll with `sched_yield` between polls.
    Yield,
    /// Poll with `sched_yield` for `spin_us`, then block (the default).
    #[default]
    #[cfg_attr(feature = "clap", value(alias = "spin-then-block"))]
    SpinThenBlock,
}

/// The outcome of a wait.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitOutcome {
    /// The condition became true.
    Ready,
    /// The timeout passed first.
    Timeout,
    /// A termination signal arrived.
    Terminated,
}

static TERMINATION_REQUESTED: std::sync::LazyLock<std::sync::Arc<AtomicBool>> =
    std::sync::LazyLock::new(|| std::sync::Arc::new(AtomicBool::new(false)));

/// Installs SIGINT and SIGTERM handlers (signal-hook) that set a flag (see
/// [`termination_requested`]).
pub fn install_termination_handler() {
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(signal, std::sync::Arc::clone(&TERMINATION_REQUESTED)) {
            eprintln!("warning: cannot handle signal {signal}: {e}");
        }
    }
}

/// Whether SIGINT or SIGTERM arrived since [`install_termination_handler`].
pub fn termination_requested() -> bool {
    TERMINATION_REQUESTED.load(Ordering::Relaxed)
}

/// Asks the process to terminate as if a signal had arrived (tests, internal errors).
pub fn request_termination() {
    TERMINATION_REQUESTED.store(true, Ordering::SeqCst);
}

/// Makes the calling process receive SIGKILL when its parent dies (Linux `PR_SET_PDEATHSIG`),
/// and exits at once if the parent is already gone. Call first thing in a child process.
pub fn die_with_parent(expected_parent: Option<u32>) {
    // SAFETY: prctl with PR_SET_PDEATHSIG and a signal number; getppid has no preconditions.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0);
        if let Some(p) = expected_parent
            && libc::getppid() as u32 != p
        {
            libc::_exit(3);
        }
    }
}

/// Blocks until `listener` has a notification or `timeout` passes, whichever is first, then
/// consumes what arrived. The wait is `ppoll(2)` on the listener's socket, which sleeps on a
/// high-resolution timer: iceoryx2's own `timed_wait` sets the socket's `SO_RCVTIMEO`, which
/// the kernel rounds up to whole jiffies, so a 300 us wait there returned after 2 to 8 ms (the
/// cause of the realtime plant's late ticks while a peer was silent; docs/faults.md).
#[cfg(feature = "ipc")]
fn wait_for_notification(listener: &Listener<ipc::Service>, timeout: Duration) {
    use iceoryx2::prelude::FileDescriptorBased;
    // SAFETY: the descriptor belongs to `listener`, which outlives this call.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    let ts = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    let ready = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if ready > 0 {
        let _ = listener.try_wait(|_| {});
    }
}

/// Waits until `poll()` returns true, following `strategy`, for at most `timeout`.
///
/// `poll` is called first, then after every wake-up; it must drain whatever it receives.
#[cfg(feature = "ipc")]
pub fn wait_until<F: FnMut() -> bool>(
    strategy: WaitStrategy,
    spin: Duration,
    listener: &Listener<ipc::Service>,
    timeout: Duration,
    mut poll: F,
) -> WaitOutcome {
    if poll() {
        return WaitOutcome::Ready;
    }
    let start = Instant::now();
    let slice = Duration::from_millis(20);
    if matches!(strategy, WaitStrategy::Yield | WaitStrategy::SpinThenBlock) {
        let budget = if strategy == WaitStrategy::Yield { timeout } else { spin.min(timeout) };
        let mut n: u32 = 0;
        loop {
            // SAFETY: sched_yield has no preconditions.
            unsafe { libc::sched_yield() };
            if poll() {
                return WaitOutcome::Ready;
            }
            n = n.wrapping_add(1);
            if n.is_multiple_of(64) {
                if termination_requested() {
                    return WaitOutcome::Terminated;
                }
                if start.elapsed() >= budget {
                    break;
                }
            }
        }
        if strategy == WaitStrategy::Yield {
            return WaitOutcome::Timeout;
        }
    }
    loop {
        if termination_requested() {
            return WaitOutcome::Terminated;
        }
        let elapsed = start.elapsed();
        if elapsed >= timeout {
            return if poll() { WaitOutcome::Ready } else { WaitOutcome::Timeout };
        }
        wait_for_notification(listener, (timeout - elapsed).min(slice));
        if poll() {
            return WaitOutcome::Ready;
        }
    }
}

#[cfg(all(test, feature = "ipc"))]
mod tests {
    use super::*;
    use crate::ipc;
    use crate::names::RunIdentity;

    /// Regression: the listener's socket timeout has microsecond resolution and 0 means
    /// "block forever", so a wait whose remaining time fell below 1 us never returned (a realtime
    /// plant hung mid-run). Every timeout, however small, must be honoured.
    #[test]
    fn sub_microsecond_remainders_do_not_block_forever() {
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let run = RunIdentity::unique();
            let node = ipc::node(&run, "wait-test").unwrap();
            let service = ipc::create_event(&node, &run, "mrm/test/wake", 2, 2).unwrap();
            let listener = ipc::listener(&service, "mrm/test/wake").unwrap();
            for strategy in [WaitStrategy::Block, WaitStrategy::SpinThenBlock] {
                for timeout_ns in [1u64, 300, 999, 1_000, 1_500, 20_000, 50_000, 2_000_000] {
                    let start = Instant::now();
                    let outcome = wait_until(strategy, Duration::ZERO, &listener, Duration::from_nanos(timeout_ns), || false);
                    assert_eq!(outcome, WaitOutcome::Timeout);
                    assert!(start.elapsed() >= Duration::from_nanos(timeout_ns));
                }
            }
            drop(listener);
            drop(service);
            drop(node);
            done_tx.send(()).unwrap();
        });
        done_rx.recv_timeout(Duration::from_secs(10)).expect("a wait with a tiny timeout blocked for 10 s");
    }

    /// Regression: iceoryx2's `timed_wait` rounds its timeout up to whole jiffies, so the
    /// realtime plant's 300 us waits for a silent peer lasted 2 to 8 ms and every other joint
    /// missed its deadline. A wait ends at its timeout, to a fraction of a millisecond (median of
    /// 21, for a loaded machine; the jiffy-rounded wait gives at least 2 ms here).
    #[test]
    fn a_short_wait_ends_at_its_timeout_not_at_the_next_jiffy() {
        let run = RunIdentity::unique();
        let node = ipc::node(&run, "wait-test").unwrap();
        let service = ipc::create_event(&node, &run, "mrm/test/wake", 2, 2).unwrap();
        let listener = ipc::listener(&service, "mrm/test/wake").unwrap();
        let mut took: Vec<Duration> = (0..21)
            .map(|_| {
                let start = Instant::now();
                let outcome = wait_until(WaitStrategy::Block, Duration::ZERO, &listener, Duration::from_micros(300), || false);
                assert_eq!(outcome, WaitOutcome::Timeout);
                start.elapsed()
            })
            .collect();
        took.sort();
        assert!(took[10] < Duration::from_micros(1_500), "median wait {:?} for a 300 us timeout", took[10]);
    }

    /// A notification ends a blocked wait long before its timeout, and is consumed.
    #[test]
    fn a_notification_wakes_a_blocked_wait() {
        let run = RunIdentity::unique();
        let node = ipc::node(&run, "wait-test").unwrap();
        let service = ipc::create_event(&node, &run, "mrm/test/wake", 2, 2).unwrap();
        let listener = ipc::listener(&service, "mrm/test/wake").unwrap();
        let flag = std::sync::Arc::new(AtomicBool::new(false));
        let set = flag.clone();
        let waker_run = run.clone();
        let waker = std::thread::spawn(move || {
            let node = ipc::node(&waker_run, "wait-test-waker").unwrap();
            let service = ipc::open_event(&node, &waker_run, "mrm/test/wake", Duration::from_secs(1)).unwrap();
            let notifier = ipc::notifier(&service, "mrm/test/wake").unwrap();
            std::thread::sleep(Duration::from_millis(5));
            set.store(true, Ordering::SeqCst);
            notifier.notify().unwrap();
        });
        let start = Instant::now();
        let outcome =
            wait_until(WaitStrategy::Block, Duration::ZERO, &listener, Duration::from_secs(5), || flag.load(Ordering::SeqCst));
        assert_eq!(outcome, WaitOutcome::Ready);
        assert!(start.elapsed() < Duration::from_secs(1), "woken after {:?}", start.elapsed());
        waker.join().unwrap();
        // Consumed: the next wait times out rather than returning at once on a stale wake-up.
        let start = Instant::now();
        let _ = wait_until(WaitStrategy::Block, Duration::ZERO, &listener, Duration::from_millis(10), || false);
        assert!(start.elapsed() >= Duration::from_millis(10));
    }
}
