//! Logging of every process of a run through `tracing`: to stderr, which the supervisor sends
//! to the child's `logs/NAME.log` (and the user's terminal for `mrm` itself). The level comes
//! from `RUST_LOG` (default `warn`, and `error` for zenoh's crates, whose connection retries
//! warn twice per attempt; `mrm host` says itself what it waits for); iceoryx2's own log from `IOX2_LOG_LEVEL` (default warn)
//! goes through the same subscriber.

/// The filter without `RUST_LOG`.
pub const DEFAULT_FILTER: &str =
    "warn,zenoh=error,zenoh_transport=error,zenoh_link_commons=error,zenoh_link_tcp=error,zenoh_link_tls=error";

/// Installs the subscriber (once; later calls do nothing).
pub fn init() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    #[cfg(feature = "ipc")]
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
}
