//! The live view's front door: viewers that speak the protocol under its older name.
//!
//! The Foxglove SDK's server accepts the subprotocols `foxglove.sdk.v1` and `foxglove.sdk.v1.1`
//! only. Lichtblick (and Foxglove Studio builds from before the SDK) offer the same protocol
//! under its first name, `foxglove.websocket.v1`, and are turned away with HTTP 400. The view
//! therefore listens itself and hands each connection to the SDK's server on a loopback port:
//! in the client's upgrade request `foxglove.websocket.v1` is renamed `foxglove.sdk.v1`, in the
//! server's answer back again (only when the client did not offer an SDK name itself), and from
//! then on the bytes pass unchanged in both directions.

use std::net::SocketAddr;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// The protocol's first name.
const OLD_NAME: &str = "foxglove.websocket.v1";
/// The SDK's name for the same protocol.
const SDK_NAME: &str = "foxglove.sdk.v1";
/// Largest HTTP head accepted, bytes.
const MAX_HEAD: usize = 16 * 1024;

/// Accepts on `listener` and relays every connection to the SDK's server at `inner`.
pub(crate) async fn serve(listener: TcpListener, inner: SocketAddr) {
    while let Ok((client, _)) = listener.accept().await {
        tokio::spawn(async move {
            let _ = relay(client, inner).await;
        });
    }
}

/// Reads up to the end of an HTTP head (`\r\n\r\n`): the head, and what came after it.
async fn read_head(stream: &mut TcpStream) -> std::io::Result<(String, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            return Ok((String::from_utf8_lossy(&buf).into_owned(), rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, "HTTP head too long"));
        }
        let k = stream.read(&mut chunk).await?;
        if k == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..k]);
    }
}

/// The request with the old name renamed, and whether the answer must be renamed back.
fn rename_request(head: &str) -> (String, bool) {
    let offers_sdk = head.contains(SDK_NAME);
    if !head.contains(OLD_NAME) {
        return (head.to_string(), false);
    }
    (head.replace(OLD_NAME, SDK_NAME), !offers_sdk)
}

async fn relay(mut client: TcpStream, inner: SocketAddr) -> std::io::Result<()> {
    let (request, early) = read_head(&mut client).await?;
    let (request, rename_back) = rename_request(&request);
    let mut server = TcpStream::connect(inner).await?;
    server.write_all(request.as_bytes()).await?;
    server.write_all(&early).await?;
    let (answer, rest) = read_head(&mut server).await?;
    let answer = if rename_back { answer.replace(SDK_NAME, OLD_NAME) } else { answer };
    client.write_all(answer.as_bytes()).await?;
    client.write_all(&rest).await?;
    tokio::io::copy_bidirectional(&mut client, &mut server).await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_client_that_offers_the_old_name_alone_gets_it_back() {
        let old = "GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n";
        assert_eq!(rename_request(old), (old.replace(OLD_NAME, SDK_NAME), true));
        let both = "GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n";
        assert!(!rename_request(both).1);
        let sdk = "GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.sdk.v1.1\r\n\r\n";
        assert_eq!(rename_request(sdk), (sdk.to_string(), false));
    }
}
