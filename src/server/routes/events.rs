//! `GET /v1/events` (filters and cursor paging in the store's one order: time, then id) and
//! `GET /v1/events/{id}`.

use crate::memory::event::{Event, EventId, EventKind};
use crate::memory::store::{EventQuery, TimeOrder};
use crate::server::AppState;
use crate::server::describe::ThingSelector;
use crate::server::error::{ApiError, ApiPath, ApiQuery, ErrorBody};
use crate::server::routes::scene::current_moment;
use crate::server::time::parse_time;
use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Events a page holds when the request names no limit.
pub const DEFAULT_PAGE: u64 = 100;
/// The most events one page holds.
pub const MAX_PAGE: u64 = 1000;

/// One page of events.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EventPage {
    /// The events, by time and then id (ascending, or descending with `order=desc`).
    pub events: Vec<Event>,
    /// Pass as `cursor` for the next page; null when this page was the last.
    pub next_cursor: Option<EventId>,
}

/// Oldest or newest first, by time and then id.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Order {
    /// Oldest first.
    #[default]
    Asc,
    /// Newest first.
    Desc,
}

/// The filters of `GET /v1/events`; absent ones do not filter.
#[derive(Clone, Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct EventParams {
    /// Event kinds, comma-separated (`touch_start,pick_up`).
    pub kind: Option<String>,
    /// The thing the event is about: an id (`hand-1`, `obj-3`) or a description.
    pub subject: Option<String>,
    /// The second thing (touched, pointed at, picked up): an id or a description
    /// ("green", "the small blue ball") that fits one object of the scene now.
    pub object: Option<String>,
    /// Events at or after this time: RFC 3339, or seconds of the session.
    pub since: Option<String>,
    /// Events at or before this time: RFC 3339, or seconds of the session.
    pub until: Option<String>,
    /// Events a page holds, 1 to 1000 (default 100).
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<u64>,
    /// The previous page's `next_cursor`.
    pub cursor: Option<String>,
    /// `asc` (default) or `desc`.
    #[param(inline)]
    pub order: Option<Order>,
}

/// Parses a comma-separated list of kinds.
pub fn parse_kinds(name: &str, text: &str) -> Result<Vec<EventKind>, ApiError> {
    text.split(',')
        .map(str::trim)
        .filter(|k| !k.is_empty())
        .map(|k| {
            k.parse::<EventKind>().map_err(|problem| {
                ApiError::invalid_parameter(format!(
                    "{name}: {problem}; kinds are {}",
                    EventKind::ALL.map(EventKind::as_str).join(", ")
                ))
            })
        })
        .collect()
}

impl EventParams {
    /// The store query these parameters ask for.
    pub fn to_query(&self, state: &AppState) -> Result<EventQuery, ApiError> {
        let limit = self.limit.unwrap_or(DEFAULT_PAGE);
        if !(1..=MAX_PAGE).contains(&limit) {
            return Err(ApiError::unprocessable(
                "bad_limit",
                format!("limit must be between 1 and {MAX_PAGE}, got {limit}"),
            ));
        }
        let start = state.live().session_start;
        let since = self
            .since
            .as_deref()
            .map(|t| parse_time("since", t, start))
            .transpose()?;
        let until = self
            .until
            .as_deref()
            .map(|t| parse_time("until", t, start))
            .transpose()?;
        if let (Some(s), Some(u)) = (since, until)
            && s.0 > u.0
        {
            return Err(ApiError::unprocessable(
                "bad_time_range",
                format!("since ({:.3} s) is after until ({:.3} s)", s.0, u.0),
            ));
        }
        let resolve = |name: &str, text: &Option<String>| -> Result<Option<String>, ApiError> {
            text.as_deref()
                .map(|t| {
                    ThingSelector::parse(name, t)?.resolve_now(name, t, &current_moment(state))
                })
                .transpose()
        };
        let cursor = self
            .cursor
            .as_deref()
            .map(|c| {
                c.parse::<EventId>()
                    .map_err(|problem| ApiError::invalid_parameter(format!("cursor: {problem}")))
            })
            .transpose()?;
        Ok(EventQuery {
            kinds: self
                .kind
                .as_deref()
                .map(|k| parse_kinds("kind", k))
                .transpose()?
                .unwrap_or_default(),
            subject: resolve("subject", &self.subject)?,
            object: resolve("object", &self.object)?,
            subject_kind: None,
            since,
            until,
            cursor,
            order: match self.order.unwrap_or_default() {
                Order::Asc => TimeOrder::Ascending,
                Order::Desc => TimeOrder::Descending,
            },
            limit: usize::try_from(limit).unwrap_or(usize::MAX),
        })
    }
}

/// Stored events by kind, subject, object, time range; paged by cursor.
#[utoipa::path(get, path = "/v1/events", tag = "events", params(EventParams),
    responses(
        (status = 200, description = "One page of events", body = EventPage),
        (status = 400, description = "A parameter that does not parse", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 404, description = "A description fits no object now", body = ErrorBody),
        (status = 409, description = "A description fits several objects", body = ErrorBody),
        (status = 422, description = "A limit or time range that cannot be served", body = ErrorBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn events(
    State(state): State<AppState>,
    ApiQuery(params): ApiQuery<EventParams>,
) -> Result<Json<EventPage>, ApiError> {
    let query = params.to_query(&state)?;
    let page = state
        .query(move |reader| Ok(reader.events(&query)?))
        .await?;
    Ok(Json(EventPage {
        events: page.events,
        next_cursor: page.next,
    }))
}

/// One stored event.
#[utoipa::path(get, path = "/v1/events/{id}", tag = "events",
    params(("id" = String, Path, description = "An event id, `ev-N`")),
    responses(
        (status = 200, description = "The event", body = Event),
        (status = 400, description = "Not an event id", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 404, description = "No such event", body = ErrorBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn event(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<Event>, ApiError> {
    let event_id: EventId = id.parse().map_err(ApiError::invalid_parameter)?;
    state
        .query(move |reader| Ok(reader.event(event_id)?))
        .await?
        .map(Json)
        .ok_or_else(|| ApiError::not_found(format!("no event {event_id} is stored")))
}
