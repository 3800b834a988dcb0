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
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use serde::{Deserialize, Serialize};

/// The wait strategy of a process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum WaitStrategy {
    /// Block in the listener.
    Block,
    /// Poll with `sched_yield` between polls.
    Yield,
    /// Poll with `sched_yield` for `spin_us`, then block.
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

static TERMINATION_REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_termination_signal(_: libc::c_int) {
    TERMINATION_REQUESTED.store(true, Ordering::SeqCst);
}

/// Installs SIGINT and SIGTERM handlers that set a flag (see [`termination_requested`]).
pub fn install_termination_handler() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_termination_signal as *const () as usize;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGINT, &action, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &action, std::ptr::null_mut());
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

/// The shortest wait handed to the listener (shorter ones are yielded out).
const MIN_BLOCK: Duration = Duration::from_micros(20);

/// Waits until `poll()` returns true, following `strategy`, for at most `timeout`.
///
/// `poll` is called first, then after every wake-up; it must drain whatever it receives.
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
        let remaining = (timeout - elapsed).min(slice);
        if remaining < MIN_BLOCK {
            // The listener's socket timeout has microsecond resolution and 0 means "forever":
            // never block for less than that; yield out the last microseconds instead.
            // SAFETY: sched_yield has no preconditions.
            unsafe { libc::sched_yield() };
        } else {
            let _ = listener.timed_wait(|_| {}, remaining);
        }
        if poll() {
            return WaitOutcome::Ready;
        }
    }
}

#[cfg(test)]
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
}
