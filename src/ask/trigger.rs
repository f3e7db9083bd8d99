//! Conditional commands ("when I touch the blue one, give me the red one"): armed with
//! the objects resolved now, fired by the first new event that fits (or every one,
//! "whenever"). What to do is the caller's: a fired trigger hands back the command's
//! words and the ids of the objects they name.

use super::memory::{Memory, MemoryError};
use super::question::{Action, Actor, EventPattern, ReferentDescription, Role, TriggerRequest};
use super::referent::{Resolution, Resolver};
use super::speech;
use crate::memory::event::{Event, EventId, EventKind, ThingKind};
use crate::situation::moment::ObjectId;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The most triggers armed at once.
pub const MAX_TRIGGERS: usize = 256;

/// An armed conditional command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Trigger {
    /// `trg-N`.
    pub id: String,
    /// What it waits for, as asked.
    pub when: EventPattern,
    /// What it waits for, in the robot's words ("you touch the medium-sized blue box").
    pub waits_for: String,
    /// The command's words.
    pub command: String,
    /// The objects the command names, resolved when it was armed.
    pub objects: Vec<ObjectId>,
    /// Fires every time, not once.
    pub repeat: bool,
    /// How often it has fired.
    pub fired: u32,
    /// The event kinds that can fire it.
    #[schema(value_type = Vec<String>)]
    pub kinds: Vec<EventKind>,
    /// Only when the hand does it.
    pub by_hand: bool,
    /// Only when done to one of these objects (none: any object).
    pub targets: Vec<ObjectId>,
    /// Only when this object does it (an object's own happening).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor: Option<ObjectId>,
}

/// A trigger that fired, for every stream subscriber.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Fired {
    /// The trigger's id.
    pub trigger: String,
    /// The command's words ("give me the red one").
    pub command: String,
    /// The ids of the objects the command names.
    pub objects: Vec<ObjectId>,
    /// The event that fired it.
    pub event: EventId,
    /// Whether it stays armed.
    pub repeat: bool,
}

/// A referent of a command that is not one object now: the resolution, and the
/// description it came from (the caller asks which, or says there is none).
pub type Unresolved = (Resolution, ReferentDescription);

/// The armed triggers.
#[derive(Default)]
pub struct TriggerBook {
    triggers: Vec<Trigger>,
    next: u64,
}

/// A trigger ready to be added: its condition resolved to ids.
pub struct Armed {
    when: EventPattern,
    waits_for: String,
    command: String,
    objects: Vec<ObjectId>,
    repeat: bool,
    kinds: Vec<EventKind>,
    by_hand: bool,
    targets: Vec<ObjectId>,
    actor: Option<ObjectId>,
}

/// Resolves a conditional command's objects against the present: each must be one
/// object.
pub fn arm(
    request: &TriggerRequest,
    memory: &dyn Memory,
    focus: &[ObjectId],
) -> Result<Result<Armed, Unresolved>, MemoryError> {
    let now = memory.now()?;
    let resolver = Resolver::new(memory, &now, focus);
    let one =
        |d: &ReferentDescription| -> Result<Result<(ObjectId, String), Unresolved>, MemoryError> {
            Ok(match resolver.resolve(d)? {
                Resolution::Found(found) => {
                    Ok((found.object.id, speech::object_phrase(&found.object)))
                }
                other => Err((other, d.clone())),
            })
        };
    let when = &request.when;
    let (targets, target_words) = match &when.target {
        Some(d) if !d.is_any() => match one(d)? {
            Ok((id, words)) => (vec![id], format!(" {words}")),
            Err(unresolved) => return Ok(Err(unresolved)),
        },
        _ if when.action.takes_object() => (Vec::new(), " anything".to_owned()),
        _ => (Vec::new(), String::new()),
    };
    let (actor, actor_words) = match &when.actor {
        Actor::Object(d) => match one(d)? {
            Ok((id, words)) => (Some(id), words),
            Err(unresolved) => return Ok(Err(unresolved)),
        },
        Actor::Hand => (None, "you".to_owned()),
        Actor::Anyone => (None, "anyone".to_owned()),
    };
    let mut objects = Vec::new();
    for d in &request.then.objects {
        match one(d)? {
            Ok((id, _)) => objects.push(id),
            Err(unresolved) => return Ok(Err(unresolved)),
        }
    }
    Ok(Ok(Armed {
        when: when.clone(),
        waits_for: format!(
            "{actor_words} {}{target_words}",
            speech::infinitive(when.action)
        ),
        command: request.then.words.clone(),
        objects,
        repeat: request.repeat,
        kinds: when.event_kinds(),
        by_hand: matches!(when.actor, Actor::Hand) && when.action.takes_object(),
        targets,
        actor,
    }))
}

impl TriggerBook {
    /// Adds an armed trigger; `None` when [`MAX_TRIGGERS`] are armed already.
    pub fn add(&mut self, armed: Armed) -> Option<Trigger> {
        if self.triggers.len() >= MAX_TRIGGERS {
            return None;
        }
        self.next += 1;
        let trigger = Trigger {
            id: format!("trg-{}", self.next),
            when: armed.when,
            waits_for: armed.waits_for,
            command: armed.command,
            objects: armed.objects,
            repeat: armed.repeat,
            fired: 0,
            kinds: armed.kinds,
            by_hand: armed.by_hand,
            targets: armed.targets,
            actor: armed.actor,
        };
        self.triggers.push(trigger.clone());
        Some(trigger)
    }

    /// The armed triggers, oldest first.
    pub fn list(&self) -> &[Trigger] {
        &self.triggers
    }

    /// Disarms one; whether it was armed.
    pub fn remove(&mut self, id: &str) -> bool {
        let before = self.triggers.len();
        self.triggers.retain(|t| t.id != id);
        self.triggers.len() < before
    }

    /// The triggers `event` fires; one-shot ones are disarmed.
    pub fn on_event(&mut self, event: &Event) -> Vec<Fired> {
        let mut fired = Vec::new();
        for trigger in &mut self.triggers {
            if !fits(trigger, event) {
                continue;
            }
            trigger.fired += 1;
            fired.push(Fired {
                trigger: trigger.id.clone(),
                command: trigger.command.clone(),
                objects: trigger.objects.clone(),
                event: event.id,
                repeat: trigger.repeat,
            });
        }
        self.triggers.retain(|t| t.repeat || t.fired == 0);
        fired
    }
}

/// Whether `event` is what `trigger` waits for.
fn fits(trigger: &Trigger, event: &Event) -> bool {
    let Some(role) = trigger
        .when
        .events()
        .into_iter()
        .find(|(k, _)| *k == event.kind)
        .map(|(_, role)| role)
    else {
        return false;
    };
    if trigger.by_hand && event.subject.kind != ThingKind::Hand && role == Role::Object {
        return false;
    }
    let acted_on = match role {
        Role::Object => event.object.as_ref(),
        Role::Subject => Some(&event.subject),
    };
    let id_of =
        |t: Option<&crate::memory::event::ThingRef>| t.and_then(|t| t.id.parse::<ObjectId>().ok());
    if !trigger.targets.is_empty()
        && !id_of(acted_on).is_some_and(|id| trigger.targets.contains(&id))
    {
        return false;
    }
    if let Some(actor) = trigger.actor
        && id_of(Some(&event.subject)) != Some(actor)
    {
        return false;
    }
    // A hand's own motion is not "moving" an object.
    !(trigger.when.action == Action::Move
        && role == Role::Subject
        && event.subject.kind != ThingKind::Object)
}
