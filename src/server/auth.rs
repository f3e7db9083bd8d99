//! Who may talk to the server. Loopback by default; a server reachable from elsewhere
//! needs a bearer token, checked on every route and on the WebSocket upgrade. Every
//! request must name this server in its `Host` ([`super::host`]). Also the header-size
//! limit (hyper's own limit is far larger than any client of ours needs).

use super::error::ApiError;
use super::host::HostPolicy;
use super::{AppState, ServerError};
use axum::extract::{Request, State};
use axum::http::{StatusCode, Version, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::net::SocketAddr;
use std::sync::Arc;

/// Refuses to expose the API off loopback without a token.
pub fn check_exposure(addr: SocketAddr, token: Option<&str>) -> Result<(), ServerError> {
    if addr.ip().is_loopback() || token.is_some() {
        Ok(())
    } else {
        Err(ServerError::TokenRequired { addr })
    }
}

/// Compares in time independent of where the first difference lies, so the token
/// cannot be guessed a byte at a time from response times.
fn same_secret(given: &[u8], expected: &[u8]) -> bool {
    let mut diff = given.len() ^ expected.len();
    for (i, e) in expected.iter().enumerate() {
        diff |= usize::from(given.get(i).copied().unwrap_or(!e) ^ e);
    }
    diff == 0
}

/// Middleware: with a token configured, every request must carry it.
pub async fn require_token(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Response {
    let Some(expected) = state.token() else {
        return next.run(request).await;
    };
    let given = request
        .headers()
        .get(header::AUTHORIZATION)
        .map(|v| v.to_str().ok().and_then(bearer_token));
    match given {
        Some(Some(token)) if same_secret(token.as_bytes(), expected.as_bytes()) => {
            next.run(request).await
        }
        Some(Some(_)) => unauthorized("the bearer token is not the server's"),
        Some(None) => unauthorized(
            "the Authorization header is not 'Bearer <token>' (the scheme, a space, the token)",
        ),
        None => unauthorized("this server needs 'Authorization: Bearer <token>'"),
    }
}

/// The token of `Bearer <token>`: the scheme in any case, one or more spaces, one
/// token68 (RFC 7235 §2.1, RFC 6750 §2.1); `None` for anything else.
fn bearer_token(value: &str) -> Option<&str> {
    let (scheme, rest) = value.trim_matches(' ').split_once(' ')?;
    let token = rest.trim_start_matches(' ');
    let token68 = |c: char| c.is_ascii_alphanumeric() || "-._~+/".contains(c);
    let (body, padding) = token.split_at(token.trim_end_matches('=').len());
    (scheme.eq_ignore_ascii_case("bearer")
        && !body.is_empty()
        && body.chars().all(token68)
        && padding.chars().all(|c| c == '='))
    .then_some(token)
}

/// Middleware: the request must name this server (`Host`, or the authority of an
/// absolute target); see [`super::host`]. An HTTP/1.1 request without `Host` is
/// malformed (RFC 9112 §3.2); an HTTP/1.0 one, which no browser sends, passes.
pub async fn check_host(
    State(policy): State<Arc<HostPolicy>>,
    request: Request,
    next: Next,
) -> Response {
    let named = match request.uri().authority() {
        Some(authority) => Some(authority.as_str().to_string()),
        None => request
            .headers()
            .get(header::HOST)
            .map(|v| String::from_utf8_lossy(v.as_bytes()).into_owned()),
    };
    match named {
        Some(host) if policy.allows(&host) => next.run(request).await,
        Some(host) => ApiError::new(
            StatusCode::MISDIRECTED_REQUEST,
            "host_not_allowed",
            format!(
                "Host '{host}' is not a name of this server (listening on {}); if it is, add it to server.allowed_hosts",
                policy.bound()
            ),
        )
        .into_response(),
        None if request.version() <= Version::HTTP_10 => next.run(request).await,
        None => ApiError::new(
            StatusCode::BAD_REQUEST,
            "missing_host",
            "an HTTP/1.1 request must carry a Host header",
        )
        .into_response(),
    }
}

fn unauthorized(message: &str) -> Response {
    let mut response =
        ApiError::new(StatusCode::UNAUTHORIZED, "unauthorized", message).into_response();
    response.headers_mut().insert(
        header::WWW_AUTHENTICATE,
        header::HeaderValue::from_static("Bearer"),
    );
    response
}

/// Middleware: refuses requests whose headers add up to more than the configured size.
pub async fn limit_headers(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Response {
    let limit = state.config().max_header_bytes;
    let size: usize = request
        .headers()
        .iter()
        .map(|(name, value)| name.as_str().len() + value.len())
        .sum();
    if size > limit {
        return ApiError::new(
            StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
            "headers_too_large",
            format!("request headers take {size} bytes; the limit is {limit}"),
        )
        .into_response();
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_compare_whole() {
        assert!(same_secret(b"abc", b"abc"));
        assert!(!same_secret(b"abd", b"abc"));
        assert!(!same_secret(b"ab", b"abc"));
        assert!(!same_secret(b"abcd", b"abc"));
        assert!(!same_secret(b"", b"abc"));
    }

    #[test]
    fn the_bearer_scheme_is_case_insensitive_and_the_token_whole() {
        for (value, token) in [
            ("Bearer s3cret", Some("s3cret")),
            ("bearer s3cret", Some("s3cret")),
            ("BEARER s3cret", Some("s3cret")),
            ("BeArEr    s3cret  ", Some("s3cret")),
            ("Bearer abc-._~+/==", Some("abc-._~+/==")),
            ("Bearer", None),
            ("Bearer ", None),
            ("Bearers3cret", None),
            ("Basic czNjcmV0", None),
            ("Bearer s3 cret", None),
            ("Bearer ab=c", None),
            ("Bearer \ts3cret", None),
        ] {
            assert_eq!(bearer_token(value), token, "{value:?}");
        }
    }

    #[test]
    fn exposure_needs_a_token_off_loopback() {
        let lan: SocketAddr = "0.0.0.0:8080".parse().unwrap();
        let lo: SocketAddr = "127.0.0.1:8080".parse().unwrap();
        assert!(check_exposure(lo, None).is_ok());
        assert!(matches!(
            check_exposure(lan, None),
            Err(ServerError::TokenRequired { .. })
        ));
        assert!(check_exposure(lan, Some("t")).is_ok());
    }
}
