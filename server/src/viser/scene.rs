//! A scene's current state, replayed in full to every connection (the client wipes its scene on
//! each connect), and a broadcast of every later change to all open viewers.

use super::messages;
use super::wire::{Msg, encode_frame};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tokio::sync::broadcast;

pub struct Scene {
    state: Mutex<State>,
    tx: broadcast::Sender<Arc<Vec<u8>>>,
    started: Instant,
}

#[derive(Default)]
struct State {
    /// Up direction, initial camera, theme: first in every replay.
    preamble: Vec<Msg>,
    /// Scene-node create messages by name, in creation order, with their visibility.
    nodes: Vec<(String, Msg, bool)>,
    /// GUI markdown by uuid: (order, text).
    markdown: Vec<(String, f64, String)>,
}

impl Scene {
    pub fn new(preamble: Vec<Msg>) -> Arc<Scene> {
        let (tx, _) = broadcast::channel(64);
        Arc::new(Scene { state: Mutex::new(State { preamble, ..Default::default() }), tx, started: Instant::now() })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn broadcast(&self, messages: &[&Msg]) {
        // No receivers is fine: nobody is watching.
        let _ = self.tx.send(Arc::new(encode_frame(messages, self.now())));
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Vec<u8>>> {
        self.tx.subscribe()
    }

    pub fn viewers(&self) -> usize {
        self.tx.receiver_count()
    }

    /// Everything a new connection needs, as one frame ending with `ReplayDoneMessage`.
    pub fn replay(&self) -> Vec<u8> {
        let state = self.lock();
        let mut owned = Vec::new();
        for (name, _, visible) in &state.nodes {
            owned.push(messages::visibility(name, *visible));
        }
        for (uuid, order, text) in &state.markdown {
            owned.push(messages::gui_markdown(uuid, *order, text));
        }
        let done = messages::replay_done();
        let mut all: Vec<&Msg> = state.preamble.iter().collect();
        for (i, (_, create, _)) in state.nodes.iter().enumerate() {
            all.push(create);
            all.push(&owned[i]);
        }
        all.extend(owned[state.nodes.len()..].iter());
        all.push(&done);
        encode_frame(&all, self.now())
    }

    /// Creates or replaces a node, and tells every viewer.
    pub fn set_node(&self, name: &str, create: Msg, visible: bool) {
        let vis = messages::visibility(name, visible);
        self.broadcast(&[&create, &vis]);
        let mut state = self.lock();
        match state.nodes.iter_mut().find(|(n, _, _)| n == name) {
            Some(slot) => *slot = (name.to_string(), create, visible),
            None => state.nodes.push((name.to_string(), create, visible)),
        }
    }

    pub fn has_node(&self, name: &str) -> bool {
        self.lock().nodes.iter().any(|(n, _, _)| n == name)
    }

    /// Sets a markdown panel's text (created on first use).
    pub fn set_markdown(&self, uuid: &str, order: f64, text: &str) {
        let mut state = self.lock();
        let existing = state.markdown.iter_mut().find(|(u, _, _)| u == uuid);
        let msg = match existing {
            Some(slot) if slot.2 == text => return,
            Some(slot) => {
                slot.2 = text.to_string();
                messages::gui_update(uuid, text)
            }
            None => {
                state.markdown.push((uuid.to_string(), order, text.to_string()));
                messages::gui_markdown(uuid, order, text)
            }
        };
        drop(state);
        self.broadcast(&[&msg]);
    }
}
