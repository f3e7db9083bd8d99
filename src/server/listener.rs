//! The listening socket as axum's `serve` takes it, and what each accepted connection
//! is wrapped in.
//!
//! hyper answers a request it cannot parse (a malformed request line or header, too
//! many headers or a head larger than its buffer, a target too long) itself, before
//! any route or middleware sees it, with an empty body — and offers no hook to change
//! that reply. So the connection's write side recognises that one reply, a bodiless
//! 400, 414 or 431 head, and puts the API's JSON error form in its place
//! ([`hyper_reply`]). No route answers an error without a JSON body
//! ([`super::error::json_errors`] makes sure), so only hyper's replies match.
//!
//! The socket is shared with the connection's [`SocketProbe`], which the stream's
//! writer uses to see how many bytes wait in the kernel for a slow subscriber.

use super::error::{ApiError, status_code_name};
use axum::extract::connect_info::Connected;
use axum::http::StatusCode;
use axum::serve::IncomingStream;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::{Arc, Weak};
use std::task::{Context, Poll, ready};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};

/// Pause after an accept error that is not the peer's (out of file descriptors, ...),
/// so a persistent one does not spin.
const ACCEPT_ERROR_PAUSE: Duration = Duration::from_secs(1);

/// A TCP listener whose connections are [`ApiStream`]s.
pub struct ApiListener {
    inner: TcpListener,
}

impl ApiListener {
    /// Wraps a bound listener.
    pub fn new(inner: TcpListener) -> Self {
        Self { inner }
    }
}

impl axum::serve::Listener for ApiListener {
    type Io = ApiStream;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        loop {
            match self.inner.accept().await {
                Ok((stream, addr)) => return (ApiStream::new(stream), addr),
                // A peer that went away between SYN and accept is its own business.
                Err(e) if is_peer_error(&e) => continue,
                Err(e) => {
                    tracing::error!(error = %e, "accepting an API connection failed");
                    tokio::time::sleep(ACCEPT_ERROR_PAUSE).await;
                }
            }
        }
    }

    fn local_addr(&self) -> io::Result<Self::Addr> {
        self.inner.local_addr()
    }
}

fn is_peer_error(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
    )
}

/// One accepted connection: reads and writes pass through, except hyper's own error
/// reply, which is rewritten as JSON.
pub struct ApiStream {
    socket: Arc<TcpStream>,
    rewrite: Option<Rewrite>,
}

/// A replacement reply being written in place of hyper's.
struct Rewrite {
    bytes: Vec<u8>,
    written: usize,
    /// How many bytes of hyper's reply the replacement stands for (reported to hyper as
    /// written once the replacement is out).
    replaces: usize,
}

impl ApiStream {
    fn new(socket: TcpStream) -> Self {
        Self {
            socket: Arc::new(socket),
            rewrite: None,
        }
    }

    /// A handle on the socket that does not keep it open.
    pub fn probe(&self) -> SocketProbe {
        SocketProbe {
            socket: Arc::downgrade(&self.socket),
        }
    }
}

impl AsyncRead for ApiStream {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        loop {
            ready!(self.socket.poll_read_ready(cx))?;
            match self.socket.try_read(buf.initialize_unfilled()) {
                Ok(n) => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                // The readiness was stale; `try_read` cleared it, so the next poll waits.
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => continue,
                Err(e) => return Poll::Ready(Err(e)),
            }
        }
    }
}

impl ApiStream {
    fn poll_write_raw(&self, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        loop {
            ready!(self.socket.poll_write_ready(cx))?;
            match self.socket.try_write(buf) {
                Ok(n) => return Poll::Ready(Ok(n)),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => continue,
                Err(e) => return Poll::Ready(Err(e)),
            }
        }
    }
}

impl AsyncWrite for ApiStream {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        if self.rewrite.is_none() {
            match hyper_reply(buf) {
                Some(bytes) => {
                    self.rewrite = Some(Rewrite {
                        bytes,
                        written: 0,
                        replaces: buf.len(),
                    })
                }
                None => return self.poll_write_raw(cx, buf),
            }
        }
        // hyper retries the same bytes until they are reported written.
        loop {
            let Some(rewrite) = self.rewrite.as_ref() else {
                return Poll::Ready(Ok(0));
            };
            if rewrite.written == rewrite.bytes.len() {
                let replaces = rewrite.replaces;
                self.rewrite = None;
                return Poll::Ready(Ok(replaces));
            }
            let n = ready!(self.poll_write_raw(cx, &rewrite.bytes[rewrite.written..]))?;
            if n == 0 {
                return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
            }
            if let Some(rewrite) = self.rewrite.as_mut() {
                rewrite.written += n;
            }
        }
    }

    fn poll_flush(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(socket2::SockRef::from(&*self.socket).shutdown(std::net::Shutdown::Write))
    }

    // One buffer per write, so hyper's reply head always arrives whole (hyper then
    // flattens its head and body into one buffer).
    fn is_write_vectored(&self) -> bool {
        false
    }
}

/// A connection's socket, seen from a handler without owning it.
#[derive(Clone, Debug)]
pub struct SocketProbe {
    socket: Weak<TcpStream>,
}

impl SocketProbe {
    /// Bytes written to the socket that the peer has not acknowledged yet (Linux's
    /// `SIOCOUTQ`): what waits in the kernel for a slow reader. `None` when the socket
    /// is gone or the platform cannot tell.
    pub fn unsent_bytes(&self) -> Option<usize> {
        let socket = self.socket.upgrade()?;
        unsent_bytes(&socket)
    }

    /// Sets the kernel's send buffer for this socket (the kernel may round it up).
    pub fn set_send_buffer(&self, bytes: usize) -> io::Result<()> {
        match self.socket.upgrade() {
            Some(socket) => socket2::SockRef::from(&*socket).set_send_buffer_size(bytes),
            None => Err(io::ErrorKind::NotConnected.into()),
        }
    }
}

#[cfg(target_os = "linux")]
fn unsent_bytes(socket: &TcpStream) -> Option<usize> {
    use std::os::fd::AsRawFd;
    let mut queued: libc::c_int = 0;
    // SAFETY: SIOCOUTQ (TIOCOUTQ) writes one int through the pointer, which points at a
    // live local; the descriptor belongs to `socket`, which the caller keeps alive.
    let rc = unsafe { libc::ioctl(socket.as_raw_fd(), libc::TIOCOUTQ, &mut queued) };
    if rc == 0 {
        usize::try_from(queued).ok()
    } else {
        None
    }
}

#[cfg(not(target_os = "linux"))]
fn unsent_bytes(_socket: &TcpStream) -> Option<usize> {
    None
}

/// What each request learns about its connection (axum's `ConnectInfo`).
#[derive(Clone, Debug)]
pub struct ConnectionInfo {
    /// The peer's address.
    pub peer: SocketAddr,
    /// The socket, for the stream's writer.
    pub probe: SocketProbe,
}

impl Connected<IncomingStream<'_, ApiListener>> for ConnectionInfo {
    fn connect_info(stream: IncomingStream<'_, ApiListener>) -> Self {
        Self {
            peer: *stream.remote_addr(),
            probe: stream.io().probe(),
        }
    }
}

/// The statuses hyper answers by itself, with the JSON code and message each gets.
fn hyper_error(status: StatusCode) -> Option<&'static str> {
    match status {
        StatusCode::BAD_REQUEST => Some(
            "the request line or a header is not valid HTTP/1.1 (or the request is HTTP/2 without prior knowledge); nothing was done",
        ),
        StatusCode::URI_TOO_LONG => Some("the request target is longer than the server reads"),
        StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE => Some(
            "the request head is larger than the server reads (more than 100 header fields, or about 400 KiB before its end); server.max_header_bytes is the limit a request passing that gets",
        ),
        _ => None,
    }
}

/// When `head` is hyper's own error reply — exactly one bodiless response head with
/// status 400, 414 or 431 and `content-length: 0` — the same reply with the API's JSON
/// error body; otherwise `None`.
pub fn hyper_reply(head: &[u8]) -> Option<Vec<u8>> {
    let rest = head
        .strip_prefix(b"HTTP/1.1 ")
        .or_else(|| head.strip_prefix(b"HTTP/1.0 "))?;
    let end = head.windows(4).position(|w| w == b"\r\n\r\n")?;
    if end + 4 != head.len() {
        return None;
    }
    let status = StatusCode::from_bytes(rest.get(..3)?).ok()?;
    let message = hyper_error(status)?;
    let text = std::str::from_utf8(&head[..end]).ok()?;
    let mut lines = text.split("\r\n");
    let status_line = lines.next()?;
    let mut kept = Vec::new();
    let mut bodiless = false;
    for line in lines {
        let (name, value) = line.split_once(':')?;
        match name.trim().to_ascii_lowercase().as_str() {
            "content-length" => bodiless = value.trim() == "0",
            "content-type" => return None,
            "connection" => {}
            _ => kept.push(line),
        }
    }
    if !bodiless {
        return None;
    }
    let body = serde_json::to_vec(&ApiError::new(status, status_code_name(status), message).body())
        .ok()?;
    let mut reply = format!(
        "{status_line}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n",
        body.len()
    );
    for line in kept {
        reply.push_str(line);
        reply.push_str("\r\n");
    }
    reply.push_str("\r\n");
    let mut bytes = reply.into_bytes();
    bytes.extend_from_slice(&body);
    Some(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split(reply: &[u8]) -> (String, serde_json::Value) {
        let text = std::str::from_utf8(reply).unwrap();
        let (head, body) = text.split_once("\r\n\r\n").unwrap();
        (head.to_string(), serde_json::from_str(body).unwrap())
    }

    #[test]
    fn hypers_bodiless_errors_become_json() {
        let cases = [
            ("400 Bad Request", "bad_request"),
            ("414 URI Too Long", "uri_too_long"),
            ("431 Request Header Fields Too Large", "headers_too_large"),
        ];
        for (status, code) in cases {
            let head = format!(
                "HTTP/1.1 {status}\r\ncontent-length: 0\r\ndate: Fri, 01 May 2026 10:00:00 GMT\r\n\r\n"
            );
            let reply = hyper_reply(head.as_bytes()).unwrap_or_else(|| panic!("{status}"));
            let (head, body) = split(&reply);
            assert!(
                head.starts_with(&format!("HTTP/1.1 {status}\r\n")),
                "{head}"
            );
            assert!(head.contains("content-type: application/json"), "{head}");
            assert!(
                head.contains("date: Fri, 01 May 2026 10:00:00 GMT"),
                "{head}"
            );
            let length: usize = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length: "))
                .unwrap()
                .parse()
                .unwrap();
            assert_eq!(length, body.to_string().len());
            assert_eq!(body["error"]["code"], code);
        }
    }

    #[test]
    fn replies_of_the_routes_pass_untouched() {
        let json_error = b"HTTP/1.1 400 Bad Request\r\ncontent-type: application/json\r\ncontent-length: 0\r\n\r\n";
        let with_body = b"HTTP/1.1 400 Bad Request\r\ncontent-length: 2\r\n\r\n{}";
        let other_status = b"HTTP/1.1 404 Not Found\r\ncontent-length: 0\r\n\r\n";
        let success = b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n";
        let not_a_head = b"{\"error\": \"HTTP/1.1 400 Bad Request\r\n\r\n\"}";
        let partial = b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n";
        for bytes in [
            &json_error[..],
            with_body,
            other_status,
            success,
            not_a_head,
            partial,
        ] {
            assert_eq!(
                hyper_reply(bytes),
                None,
                "{}",
                String::from_utf8_lossy(bytes)
            );
        }
    }
}
