//! A Foxglove WebSocket client that subscribes to every channel of a live view and counts what
//! it receives: the viewer `mrm bench soak --view` keeps attached for the whole soak.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

/// What the client received.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClientStats {
    /// Whether it connected.
    pub connected: bool,
    /// Data messages received.
    pub messages: u64,
    /// Their bytes.
    pub bytes: u64,
}

/// A client running on a thread of its own (see the module docs).
pub struct ViewClient {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<ClientStats>>,
}

impl ViewClient {
    /// Connects to `url` (`ws://HOST:PORT`), retrying for up to `connect_timeout`, and reads
    /// until the server closes or [`ViewClient::finish`].
    pub fn start(url: &str, connect_timeout: Duration) -> ViewClient {
        let stop = Arc::new(AtomicBool::new(false));
        let (url, stop_flag) = (url.to_string(), stop.clone());
        let handle = std::thread::Builder::new()
            .name("view-client".into())
            .spawn(move || {
                let Ok(runtime) = tokio::runtime::Builder::new_current_thread().enable_all().build() else {
                    return ClientStats::default();
                };
                runtime.block_on(read_all(&url, connect_timeout, &stop_flag))
            })
            .ok();
        ViewClient { stop, handle }
    }

    /// Stops reading and returns what was received.
    pub fn finish(mut self) -> ClientStats {
        self.stop.store(true, Ordering::Release);
        self.handle.take().and_then(|h| h.join().ok()).unwrap_or_default()
    }
}

async fn read_all(url: &str, connect_timeout: Duration, stop: &AtomicBool) -> ClientStats {
    let mut stats = ClientStats::default();
    let deadline = tokio::time::Instant::now() + connect_timeout;
    let mut ws = loop {
        let Ok(mut request) = url.into_client_request() else { return stats };
        request.headers_mut().insert("Sec-WebSocket-Protocol", HeaderValue::from_static("foxglove.sdk.v1"));
        match tokio_tungstenite::connect_async(request).await {
            Ok((ws, _)) => break ws,
            Err(_) if tokio::time::Instant::now() < deadline && !stop.load(Ordering::Acquire) => {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(_) => return stats,
        }
    };
    stats.connected = true;
    let mut next_subscription = 1u32;
    while !stop.load(Ordering::Acquire) {
        let frame = match tokio::time::timeout(Duration::from_millis(200), ws.next()).await {
            Err(_) => continue,
            Ok(None | Some(Err(_))) => break,
            Ok(Some(Ok(frame))) => frame,
        };
        match frame {
            Message::Text(text) => {
                let Ok(msg) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
                if msg["op"] != "advertise" {
                    continue;
                }
                let subscriptions: Vec<serde_json::Value> = msg["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|c| c["id"].as_u64())
                    .map(|channel| {
                        next_subscription += 1;
                        serde_json::json!({ "id": next_subscription, "channelId": channel })
                    })
                    .collect();
                let subscribe = serde_json::json!({ "op": "subscribe", "subscriptions": subscriptions });
                if ws.send(Message::Text(subscribe.to_string().into())).await.is_err() {
                    break;
                }
            }
            Message::Binary(data) if data.first() == Some(&1) => {
                stats.messages += 1;
                stats.bytes += data.len() as u64;
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    stats
}
