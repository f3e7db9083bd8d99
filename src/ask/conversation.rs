//! What each conversation spoke of last, so a follow-up's "it" ("where is it now",
//! after a question about the red box) means that object. A conversation is named by
//! the caller (`conversation` in a request); idle ones are forgotten.

use crate::situation::moment::ObjectId;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// How long an idle conversation is remembered.
pub const CONVERSATION_IDLE: Duration = Duration::from_secs(30 * 60);
/// The most conversations remembered at once; the longest idle goes first.
pub const MAX_CONVERSATIONS: usize = 1024;
/// The longest conversation id taken, characters.
pub const MAX_CONVERSATION_ID: usize = 128;

struct Entry {
    focus: Vec<ObjectId>,
    last_heard: Instant,
}

/// The conversations' focus objects.
#[derive(Default)]
pub struct Conversations {
    entries: HashMap<String, Entry>,
}

impl Conversations {
    /// The objects conversation `id` spoke of last (none for a new or forgotten one).
    pub fn focus(&self, id: &str, now: Instant) -> Vec<ObjectId> {
        self.entries
            .get(id)
            .filter(|e| now.saturating_duration_since(e.last_heard) <= CONVERSATION_IDLE)
            .map(|e| e.focus.clone())
            .unwrap_or_default()
    }

    /// Notes what conversation `id` now speaks of. An empty focus (a reply about
    /// nothing in particular) keeps the previous one.
    pub fn remember(&mut self, id: &str, focus: Vec<ObjectId>, now: Instant) {
        self.entries
            .retain(|_, e| now.saturating_duration_since(e.last_heard) <= CONVERSATION_IDLE);
        if !self.entries.contains_key(id) && self.entries.len() >= MAX_CONVERSATIONS {
            let oldest = self
                .entries
                .iter()
                .min_by_key(|(_, e)| e.last_heard)
                .map(|(k, _)| k.clone());
            if let Some(oldest) = oldest {
                self.entries.remove(&oldest);
            }
        }
        let entry = self.entries.entry(id.to_owned()).or_insert(Entry {
            focus: Vec::new(),
            last_heard: now,
        });
        entry.last_heard = now;
        if !focus.is_empty() {
            entry.focus = focus;
        }
    }

    /// How many conversations are remembered.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_conversation_keeps_its_focus_until_it_idles_out() {
        let t0 = Instant::now();
        let mut c = Conversations::default();
        assert!(c.focus("a", t0).is_empty());
        c.remember("a", vec![ObjectId(2)], t0);
        c.remember("b", vec![ObjectId(5)], t0);
        assert_eq!(c.focus("a", t0), [ObjectId(2)]);
        c.remember("a", Vec::new(), t0 + Duration::from_secs(1));
        assert_eq!(
            c.focus("a", t0),
            [ObjectId(2)],
            "an empty focus keeps the last"
        );
        let later = t0 + CONVERSATION_IDLE + Duration::from_secs(2);
        assert!(c.focus("b", later).is_empty());
        c.remember("c", vec![ObjectId(1)], later);
        assert_eq!(c.len(), 1, "idle ones are dropped");
    }

    #[test]
    fn the_longest_idle_conversation_makes_room() {
        let t0 = Instant::now();
        let mut c = Conversations::default();
        for n in 0..MAX_CONVERSATIONS {
            c.remember(
                &n.to_string(),
                vec![ObjectId(1)],
                t0 + Duration::from_millis(n as u64),
            );
        }
        c.remember("new", vec![ObjectId(9)], t0 + Duration::from_secs(10));
        assert_eq!(c.len(), MAX_CONVERSATIONS);
        assert!(c.focus("0", t0 + Duration::from_secs(10)).is_empty());
        assert_eq!(c.focus("new", t0 + Duration::from_secs(10)), [ObjectId(9)]);
    }
}
