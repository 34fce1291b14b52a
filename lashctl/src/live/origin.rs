//! The Foxglove server's front door. A browser lets any web page open a WebSocket to
//! `ws://127.0.0.1:8765` and says which page asks in the handshake's `Origin` header, so
//! without a check a page the user merely visits could read the live loop. The SDK's
//! server has no such check; this door listens on the user's address, reads the
//! handshake's head, answers a foreign origin with `403 Forbidden`, and splices every
//! other connection to the SDK's server on a loopback port of its own.
//!
//! Let in: no `Origin` (native clients, Foxglove's desktop app, scripts), Foxglove's web
//! app, pages of this machine (`localhost`, `127.0.0.1`, `[::1]`, any port), and each
//! `--allow-origin`.

use std::io::{Read as _, Write as _};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::time::Duration;

/// Origins let in without `--allow-origin`.
const FOXGLOVE_APPS: [&str; 2] = ["https://app.foxglove.dev", "https://studio.foxglove.dev"];

/// The most a handshake's head may take (bytes): a longer one is no WebSocket client.
const MAX_HEAD: usize = 16 * 1024;

/// How long a client may take to send its handshake.
const HEAD_TIMEOUT: Duration = Duration::from_secs(5);

/// Whether a handshake from `origin` (None: the header is absent) is let in.
pub fn allowed(origin: Option<&str>, extra: &[String]) -> bool {
    let Some(origin) = origin.map(str::trim) else { return true };
    let origin = origin.trim_end_matches('/');
    if FOXGLOVE_APPS.contains(&origin) || extra.iter().any(|o| o.trim_end_matches('/') == origin) {
        return true;
    }
    // This machine's own pages, over http or https, on any port.
    let Some(rest) = origin.strip_prefix("http://").or_else(|| origin.strip_prefix("https://"))
    else {
        return false;
    };
    ["localhost", "127.0.0.1", "[::1]"].iter().any(|host| {
        rest.strip_prefix(host).is_some_and(|after| {
            after.is_empty()
                || after.strip_prefix(':').is_some_and(|p| p.bytes().all(|b| b.is_ascii_digit()))
        })
    })
}

/// The value of the `Origin` header of a request head, if it has one.
fn origin_of(head: &str) -> Option<&str> {
    head.lines().skip(1).find_map(|line| {
        let (name, value) = line.split_once(':')?;
        name.trim().eq_ignore_ascii_case("origin").then(|| value.trim())
    })
}

/// Serves `listener` on a thread of its own, each connection on one more: foreign
/// origins refused, the others spliced to `inner`. It ends with the process.
pub fn serve(listener: TcpListener, inner: SocketAddr, extra: Vec<String>) {
    let extra = Arc::new(extra);
    std::thread::spawn(move || {
        for client in listener.incoming().flatten() {
            let extra = extra.clone();
            std::thread::spawn(move || {
                let _ = handle(client, inner, &extra);
            });
        }
    });
}

fn handle(mut client: TcpStream, inner: SocketAddr, extra: &[String]) -> std::io::Result<()> {
    client.set_read_timeout(Some(HEAD_TIMEOUT))?;
    let mut head = Vec::new();
    let mut chunk = [0u8; 4096];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = client.read(&mut chunk)?;
        if n == 0 || head.len() + n > MAX_HEAD {
            return Ok(());
        }
        head.extend_from_slice(&chunk[..n]);
    }
    let text = String::from_utf8_lossy(&head);
    let origin = origin_of(&text);
    if !allowed(origin, extra) {
        // Quoted at most 200 characters, control characters escaped: it is the peer's.
        let shown: String = origin.unwrap_or_default().chars().take(200).collect();
        let shown = format!("{shown:?}");
        eprintln!(
            "lashctl foxglove: refused a connection from the web page of origin {shown} (--allow-origin lets one in)"
        );
        let body = format!("origin {shown} refused by lashctl foxglove; see --allow-origin\n");
        let reply = format!(
            "HTTP/1.1 403 Forbidden\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        client.write_all(reply.as_bytes())?;
        return client.shutdown(Shutdown::Both);
    }
    client.set_read_timeout(None)?;
    let mut server = TcpStream::connect(inner)?;
    server.write_all(&head)?;
    let (mut from_client, mut to_server) = (client.try_clone()?, server.try_clone()?);
    let upstream = std::thread::spawn(move || {
        let _ = std::io::copy(&mut from_client, &mut to_server);
        let _ = to_server.shutdown(Shutdown::Write);
    });
    let _ = std::io::copy(&mut server, &mut client);
    let _ = client.shutdown(Shutdown::Both);
    let _ = upstream.join();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn native_clients_foxglove_and_this_machine_are_let_in_and_other_pages_are_not() {
        let extra = vec!["https://plots.example.org".to_string()];
        for ok in [
            None,
            Some("https://app.foxglove.dev"),
            Some("https://app.foxglove.dev/"),
            Some("http://localhost:8080"),
            Some("http://127.0.0.1"),
            Some("https://[::1]:3000"),
            Some("https://plots.example.org"),
        ] {
            assert!(allowed(ok, &extra), "{ok:?}");
        }
        for no in [
            Some("http://evil.example"),
            Some("null"),
            Some("http://localhost.evil.example"),
            Some("http://127.0.0.1.evil.example:80"),
            Some("http://localhost:80x"),
            Some("https://app.foxglove.dev.evil.example"),
            Some(""),
        ] {
            assert!(!allowed(no, &extra), "{no:?}");
        }
    }

    #[test]
    fn the_origin_header_is_found_whatever_its_case() {
        let head = "GET / HTTP/1.1\r\nHost: x\r\nORIGIN:  http://evil.example \r\n\r\n";
        assert_eq!(origin_of(head), Some("http://evil.example"));
        assert_eq!(origin_of("GET / HTTP/1.1\r\nHost: x\r\n\r\n"), None);
    }
}
