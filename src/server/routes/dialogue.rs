//! What the dialogue routes (`/v1/ask`, `/v1/query`, `/v1/triggers`) share: the
//! conversations' focus for "it", the armed triggers and the watcher that fires them
//! on the pipeline's events, and the 422 that names a word it could not place.

use crate::ask::conversation::{Conversations, MAX_CONVERSATION_ID, Recall};
use crate::ask::trigger::{Armed, Fired, Trigger, TriggerBook};
use crate::ask::{ParseError, Reply};
use crate::server::AppState;
use crate::server::error::ApiError;
use crate::situation::moment::ObjectId;
use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;
use tokio::sync::broadcast;
use utoipa::ToSchema;

/// Fired triggers kept for slow stream pumps.
const FIRED_CAPACITY: usize = 256;

/// The dialogue's state, one per server.
pub struct Dialogue {
    conversations: Mutex<Conversations>,
    triggers: Mutex<TriggerBook>,
    fired: broadcast::Sender<Arc<Fired>>,
    watcher: OnceLock<()>,
}

impl Default for Dialogue {
    fn default() -> Self {
        Self {
            conversations: Mutex::default(),
            triggers: Mutex::default(),
            fired: broadcast::channel(FIRED_CAPACITY).0,
            watcher: OnceLock::new(),
        }
    }
}

impl Dialogue {
    /// Fired triggers, for a stream pump.
    pub fn subscribe_fired(&self) -> broadcast::Receiver<Arc<Fired>> {
        self.fired.subscribe()
    }

    /// What `conversation` spoke of and asked last.
    pub fn recall(&self, conversation: Option<&str>) -> Recall {
        conversation.map_or_else(Recall::default, |id| {
            self.conversations
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .recall(id, Instant::now())
        })
    }

    /// What `conversation` spoke of last.
    pub fn focus(&self, conversation: Option<&str>) -> Vec<ObjectId> {
        self.recall(conversation).focus
    }

    /// Notes what `conversation` speaks of after `reply`.
    pub fn remember(&self, conversation: Option<&str>, reply: &Reply) {
        if let Some(id) = conversation {
            self.conversations
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .remember(id, reply, Instant::now());
        }
    }

    /// The armed triggers.
    pub fn triggers(&self) -> Vec<Trigger> {
        self.book().list().to_vec()
    }

    /// Disarms a trigger; whether it was armed.
    pub fn disarm(&self, id: &str) -> bool {
        self.book().remove(id)
    }

    fn book(&self) -> std::sync::MutexGuard<'_, TriggerBook> {
        self.triggers.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Arms a trigger and makes sure the pipeline's events are watched for it.
    pub fn arm(&self, state: &AppState, armed: Armed) -> Result<Trigger, ApiError> {
        let trigger = self.book().add(armed).ok_or_else(|| {
            ApiError::unprocessable(
                "too_many_triggers",
                format!(
                    "{} triggers are armed already; delete some under /v1/triggers",
                    crate::ask::trigger::MAX_TRIGGERS
                ),
            )
        })?;
        self.watcher.get_or_init(|| {
            let mut events = state.live().events.subscribe();
            let dialogue = Arc::clone(state.dialogue());
            tokio::spawn(async move {
                loop {
                    match events.recv().await {
                        Ok(event) => {
                            let fired = dialogue.book().on_event(&event);
                            for f in fired {
                                // No subscriber listening is not an error.
                                let _ = dialogue.fired.send(Arc::new(f));
                            }
                        }
                        Err(broadcast::error::RecvError::Lagged(n)) => {
                            tracing::warn!(missed = n, "the trigger watcher fell behind");
                        }
                        Err(broadcast::error::RecvError::Closed) => break,
                    }
                }
            });
        });
        Ok(trigger)
    }
}

/// Checks a request's conversation id.
pub fn check_conversation(conversation: Option<&str>) -> Result<(), ApiError> {
    match conversation {
        Some(id) if id.is_empty() || id.chars().count() > MAX_CONVERSATION_ID => {
            Err(ApiError::unprocessable(
                "bad_conversation",
                format!(
                    "conversation must be 1 to {MAX_CONVERSATION_ID} characters, got {}",
                    id.chars().count()
                ),
            ))
        }
        _ => Ok(()),
    }
}

/// The 422 body for words that were not understood: the word, where it is, and a
/// form that is understood.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct NotUnderstoodBody {
    /// What went wrong.
    pub error: NotUnderstoodDetail,
}

/// `code` is `not_understood`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct NotUnderstoodDetail {
    /// `not_understood`.
    pub code: String,
    /// The sentence, and what was expected where.
    pub message: String,
    /// The word that could not be placed (absent when the sentence ended too soon).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub word: Option<String>,
    /// Where it is, counting words from 1.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub position: Option<usize>,
    /// A known word spelt like it.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub suggestion: Option<String>,
    /// A question of the same kind that is understood.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub example: Option<String>,
}

/// An error of a dialogue route: a 422 naming a word, or any other API error.
pub enum DialogueError {
    /// The words were not understood.
    NotUnderstood(Box<ParseError>),
    /// Anything else.
    Api(ApiError),
}

impl From<ApiError> for DialogueError {
    fn from(e: ApiError) -> Self {
        DialogueError::Api(e)
    }
}

impl IntoResponse for DialogueError {
    fn into_response(self) -> Response {
        match self {
            DialogueError::Api(e) => e.into_response(),
            DialogueError::NotUnderstood(p) => (
                StatusCode::UNPROCESSABLE_ENTITY,
                Json(NotUnderstoodBody {
                    error: NotUnderstoodDetail {
                        code: "not_understood".to_owned(),
                        message: p.to_string(),
                        word: p.word.clone(),
                        position: p.position,
                        suggestion: p.suggestion.clone(),
                        example: Some(p.example.clone()),
                    },
                }),
            )
                .into_response(),
        }
    }
}
