//! Errors as JSON, `{"error": {"code", "message"}}`, and the extractors that turn
//! bad requests (malformed JSON, unknown fields, wrong types, bad query strings, path
//! segments that do not decode) into a clear 4xx instead of axum's plain-text
//! rejections; [`json_errors`] catches whatever error reply is still not JSON.

use crate::memory::store::StoreError;
use axum::Json;
use axum::extract::path::ErrorKind as PathErrorKind;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde::de::DeserializeOwned;
use utoipa::ToSchema;

/// The body of every error reply.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong.
    pub error: ErrorDetail,
}

/// A machine-readable code and a sentence for a human.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize, ToSchema)]
pub struct ErrorDetail {
    /// Stable, snake_case: `malformed_json`, `invalid_parameter`, `not_found`, ...
    pub code: String,
    /// What was wrong, naming the field or value.
    pub message: String,
}

/// An error a handler answers with.
#[derive(Clone, Debug, PartialEq)]
pub struct ApiError {
    /// The HTTP status.
    pub status: StatusCode,
    /// [`ErrorDetail::code`].
    pub code: &'static str,
    /// [`ErrorDetail::message`].
    pub message: String,
}

impl ApiError {
    /// An error with any status.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
        }
    }

    /// 400: a query parameter or path segment that does not parse.
    pub fn invalid_parameter(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "invalid_parameter", message)
    }

    /// 422: well-formed, but the values cannot be served (absurd limits, unknown words).
    pub fn unprocessable(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, code, message)
    }

    /// 404: no such thing.
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", message)
    }

    /// 503: the server cannot do this now (no pipeline attached, not ready).
    pub fn unavailable(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::SERVICE_UNAVAILABLE, code, message)
    }

    /// 500: our fault; the message is logged as well.
    pub fn internal(code: &'static str, message: impl Into<String>) -> Self {
        let message = message.into();
        tracing::error!(code, %message, "internal error answering a request");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, code, message)
    }

    /// The JSON body.
    pub fn body(&self) -> ErrorBody {
        ErrorBody {
            error: ErrorDetail {
                code: self.code.to_string(),
                message: self.message.clone(),
            },
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(self.body())).into_response()
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::BadInput { .. } => ApiError::invalid_parameter(e.to_string()),
            other => ApiError::internal("store", other.to_string()),
        }
    }
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> Self {
        let (status, code) = match &r {
            JsonRejection::JsonDataError(_) => (StatusCode::UNPROCESSABLE_ENTITY, "invalid_body"),
            JsonRejection::JsonSyntaxError(_) => (StatusCode::BAD_REQUEST, "malformed_json"),
            JsonRejection::MissingJsonContentType(_) => {
                (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type")
            }
            _ if r.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                (StatusCode::PAYLOAD_TOO_LARGE, "body_too_large")
            }
            _ => (r.status(), "unreadable_body"),
        };
        ApiError::new(status, code, r.body_text())
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> Self {
        ApiError::invalid_parameter(r.body_text())
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> Self {
        let PathRejection::FailedToDeserializePathParams(failed) = &r else {
            // A route whose handler asks for parameters its path does not have.
            return ApiError::internal("path_parameters", r.body_text());
        };
        let message = match failed.kind() {
            PathErrorKind::InvalidUtf8InPathParam { key } => {
                format!("path parameter '{key}' is not valid UTF-8 once percent-decoded")
            }
            PathErrorKind::ParseErrorAtKey {
                key,
                value,
                expected_type,
            } => format!("path parameter '{key}' = '{value}' is not a {expected_type}"),
            PathErrorKind::DeserializeError {
                key,
                value,
                message,
            } => format!("path parameter '{key}' = '{value}': {message}"),
            PathErrorKind::UnsupportedType { .. } => {
                return ApiError::internal("path_parameters", failed.body_text());
            }
            other => format!("bad path parameter: {other}"),
        };
        ApiError::invalid_parameter(message)
    }
}

/// `axum::extract::Path` whose rejections are [`ApiError`]s naming the parameter.
pub struct ApiPath<T>(pub T);

impl<T, S> FromRequestParts<S> for ApiPath<T>
where
    T: DeserializeOwned + Send,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let axum::extract::Path(value) =
            axum::extract::Path::<T>::from_request_parts(parts, state).await?;
        Ok(ApiPath(value))
    }
}

/// `axum::Json` whose rejections are [`ApiError`]s.
pub struct ApiJson<T>(pub T);

impl<T, S> FromRequest<S> for ApiJson<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let Json(value) = Json::<T>::from_request(req, state).await?;
        Ok(ApiJson(value))
    }
}

/// `axum::extract::Query` whose rejections are [`ApiError`]s.
pub struct ApiQuery<T>(pub T);

impl<T, S> FromRequestParts<S> for ApiQuery<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let axum::extract::Query(value) =
            axum::extract::Query::<T>::from_request_parts(parts, state).await?;
        Ok(ApiQuery(value))
    }
}

/// The answer to a path no route serves.
pub async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::not_found(format!(
        "no route for {}; the API lives under /v1 (see api/openapi.json)",
        uri.path()
    ))
}

/// Answers 408 (JSON) when the request, body and handler included, takes longer than
/// `limit` (`server.request_timeout_ms`).
pub async fn time_limit(
    axum::extract::State(limit): axum::extract::State<std::time::Duration>,
    request: Request,
    next: axum::middleware::Next,
) -> Response {
    let what = format!("{} {}", request.method(), request.uri().path());
    match tokio::time::timeout(limit, next.run(request)).await {
        Ok(response) => response,
        Err(_) => ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            "timeout",
            format!(
                "{what} was not answered within {} ms (server.request_timeout_ms): a body sent too slowly, or a query too long",
                limit.as_millis()
            ),
        )
        .into_response(),
    }
}

/// The largest error body [`json_errors`] reads to rewrap; error texts are sentences.
const MAX_REWRAPPED_ERROR_BYTES: usize = 16 * 1024;

/// Middleware, outermost: an error reply that is not JSON (a rejection of an extractor
/// this module does not wrap, a layer's own answer) is rewritten as
/// `{"error": {"code", "message"}}`, its text kept as the message. Replies that are
/// already JSON, and successes, pass untouched.
pub async fn json_errors(request: Request, next: axum::middleware::Next) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, MAX_REWRAPPED_ERROR_BYTES)
        .await
        .map(|bytes| String::from_utf8_lossy(&bytes).trim().to_string())
        .unwrap_or_default();
    let message = if text.is_empty() {
        status.canonical_reason().unwrap_or("error").to_string()
    } else {
        text
    };
    let body = ApiError::new(status, status_code_name(status), message).body();
    let bytes = serde_json::to_vec(&body).unwrap_or_default();
    parts.headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, axum::body::Body::from(bytes))
}

/// A stable snake_case code for a status no handler named: `bad_request`,
/// `payload_too_large`, ...
pub fn status_code_name(status: StatusCode) -> &'static str {
    match status {
        StatusCode::BAD_REQUEST => "bad_request",
        StatusCode::UNAUTHORIZED => "unauthorized",
        StatusCode::FORBIDDEN => "forbidden",
        StatusCode::NOT_FOUND => "not_found",
        StatusCode::METHOD_NOT_ALLOWED => "method_not_allowed",
        StatusCode::NOT_ACCEPTABLE => "not_acceptable",
        StatusCode::REQUEST_TIMEOUT => "timeout",
        StatusCode::PAYLOAD_TOO_LARGE => "body_too_large",
        StatusCode::URI_TOO_LONG => "uri_too_long",
        StatusCode::UNSUPPORTED_MEDIA_TYPE => "unsupported_media_type",
        StatusCode::MISDIRECTED_REQUEST => "misdirected_request",
        StatusCode::UNPROCESSABLE_ENTITY => "unprocessable",
        StatusCode::UPGRADE_REQUIRED => "upgrade_required",
        StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE => "headers_too_large",
        StatusCode::SERVICE_UNAVAILABLE => "unavailable",
        StatusCode::NOT_IMPLEMENTED => "not_implemented",
        StatusCode::CONFLICT => "conflict",
        s if s.is_server_error() => "internal",
        _ => "client_error",
    }
}

/// The answer to a method a route does not take.
pub async fn method_not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        format!("{} does not take {method}", uri.path()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_body_has_code_and_message() {
        let e = ApiError::unprocessable("bad_limit", "limit must be 1..=1000, got 0");
        let json = serde_json::to_value(e.body()).unwrap();
        assert_eq!(json["error"]["code"], "bad_limit");
        assert_eq!(json["error"]["message"], "limit must be 1..=1000, got 0");
    }

    #[tokio::test]
    async fn plain_text_errors_are_rewrapped_and_json_passes() {
        use axum::routing::get;
        use tower::ServiceExt;
        let app = axum::Router::new()
            .route(
                "/plain",
                get(|| async { (StatusCode::BAD_REQUEST, "the thing is bad") }),
            )
            .route("/empty", get(|| async { StatusCode::FORBIDDEN }))
            .route(
                "/json",
                get(|| async { ApiError::unprocessable("bad_limit", "limit 0") }),
            )
            .route("/ok", get(|| async { "fine" }))
            .layer(axum::middleware::from_fn(json_errors));
        let call = |path: &'static str| {
            let app = app.clone();
            async move {
                let r = app
                    .oneshot(Request::get(path).body(axum::body::Body::empty()).unwrap())
                    .await
                    .unwrap();
                let status = r.status();
                let kind = r.headers().get(header::CONTENT_TYPE).cloned();
                let bytes = axum::body::to_bytes(r.into_body(), 1 << 16).await.unwrap();
                (status, kind, bytes)
            }
        };
        let (status, kind, bytes) = call("/plain").await;
        assert_eq!(status, StatusCode::BAD_REQUEST);
        assert_eq!(kind.unwrap(), "application/json");
        let body: ErrorBody = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(body.error.code, "bad_request");
        assert_eq!(body.error.message, "the thing is bad");
        let (_, _, bytes) = call("/empty").await;
        let body: ErrorBody = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(body.error.code, "forbidden");
        assert_eq!(body.error.message, "Forbidden");
        let (status, _, bytes) = call("/json").await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        let body: ErrorBody = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(body.error.code, "bad_limit");
        let (status, kind, bytes) = call("/ok").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(kind.unwrap(), "text/plain; charset=utf-8");
        assert_eq!(&bytes[..], b"fine");
    }
}
