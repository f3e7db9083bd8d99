//! Times in requests: an RFC 3339 instant (`2026-05-01T10:00:03.5Z`) or seconds of the
//! session (`3.5`), turned into session time with the session's start instant.

use super::error::ApiError;
use crate::frame::SessionTime;
use chrono::{DateTime, Utc};

/// Seconds of session time beyond which a time is taken as a mistake (a century).
const MAX_SESSION_SECONDS: f64 = 100.0 * 365.25 * 86_400.0;

/// Parses the query parameter `name` with value `text` into session time.
pub fn parse_time(
    name: &str,
    text: &str,
    session_start: DateTime<Utc>,
) -> Result<SessionTime, ApiError> {
    let text = text.trim();
    if let Ok(seconds) = text.parse::<f64>() {
        if !seconds.is_finite() || seconds.abs() > MAX_SESSION_SECONDS {
            return Err(ApiError::invalid_parameter(format!(
                "{name}: {text} is not a usable number of session seconds"
            )));
        }
        return Ok(SessionTime(seconds));
    }
    let instant = DateTime::parse_from_rfc3339(text).map_err(|e| {
        ApiError::invalid_parameter(format!(
            "{name}: '{text}' is neither an RFC 3339 time (2026-05-01T10:00:03Z) nor session seconds: {e}"
        ))
    })?;
    let offset = instant.with_timezone(&Utc) - session_start;
    let seconds = offset.num_microseconds().map(|us| us as f64 * 1e-6);
    match seconds {
        Some(s) if s.abs() <= MAX_SESSION_SECONDS => Ok(SessionTime(s)),
        _ => Err(ApiError::invalid_parameter(format!(
            "{name}: {text} is too far from the session's start ({session_start})"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start() -> DateTime<Utc> {
        DateTime::parse_from_rfc3339("2026-05-01T10:00:00Z")
            .unwrap()
            .with_timezone(&Utc)
    }

    #[test]
    fn rfc3339_and_seconds_give_session_time() {
        let t = parse_time("at", "2026-05-01T10:00:03.5Z", start()).unwrap();
        assert!((t.0 - 3.5).abs() < 1e-9);
        let t = parse_time("at", "2026-05-01T12:00:01+02:00", start()).unwrap();
        assert!((t.0 - 1.0).abs() < 1e-9);
        assert_eq!(
            parse_time("at", "7.25", start()).unwrap(),
            SessionTime(7.25)
        );
    }

    #[test]
    fn bad_times_name_the_parameter() {
        for bad in [
            "yesterday",
            "NaN",
            "inf",
            "1e300",
            "9999-99-99T00:00:00Z",
            "",
        ] {
            let e = parse_time("since", bad, start()).unwrap_err();
            assert_eq!(e.status, axum::http::StatusCode::BAD_REQUEST, "{bad}");
            assert!(e.message.starts_with("since:"), "{}", e.message);
        }
    }
}
