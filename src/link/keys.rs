//! The key expressions of one robot's link (docs/ARCHITECTURE.md, "Eyes and memory
//! as two processes"). The robot id is one chunk ([`super::check_robot_id`]).

use super::Role;
use crate::memory::event::EventKind;

/// The first chunk of every key.
pub const ROOT: &str = "ripley";

/// `ripley/<robot>/percepts`: the eyes' stereo percepts, one message per pair.
pub fn percepts(robot: &str) -> String {
    format!("{ROOT}/{robot}/percepts")
}

/// `ripley/<robot>/events/<kind>`: every event the memory stores, as the API gives it.
pub fn event(robot: &str, kind: EventKind) -> String {
    format!("{ROOT}/{robot}/events/{kind}")
}

/// `ripley/<robot>/events/**`: every kind.
pub fn all_events(robot: &str) -> String {
    format!("{ROOT}/{robot}/events/**")
}

/// `ripley/<robot>/moment`: the situation model's snapshot after each pair.
pub fn moment(robot: &str) -> String {
    format!("{ROOT}/{robot}/moment")
}

/// `ripley/<robot>/ask`: the queryable that answers as `POST /v1/ask` does.
pub fn ask(robot: &str) -> String {
    format!("{ROOT}/{robot}/ask")
}

/// `ripley/<robot>/alive/<eyes|memory>`: the liveliness token of each side.
pub fn alive(robot: &str, role: Role) -> String {
    format!("{ROOT}/{robot}/alive/{}", role.as_str())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_under_the_robot() {
        assert_eq!(percepts("r1"), "ripley/r1/percepts");
        assert_eq!(
            event("r1", EventKind::TouchStart),
            "ripley/r1/events/touch_start"
        );
        assert_eq!(moment("r1"), "ripley/r1/moment");
        assert_eq!(ask("r1"), "ripley/r1/ask");
        assert_eq!(alive("r1", Role::Eyes), "ripley/r1/alive/eyes");
        assert_eq!(alive("r1", Role::Memory), "ripley/r1/alive/memory");
    }
}
