//! Undo and redo over config edits: each entry holds every key it changed, as TOML before and
//! after, so undoing sends the exact prior definitions back.

use std::collections::VecDeque;

/// Undo levels kept by default (the issue asks for at least 50).
pub const DEFAULT_LEVELS: usize = 200;

/// One key's value before and after an edit, as TOML text.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyChange {
    /// Dotted config key, e.g. `vision.classes[ball].boxes`.
    pub key: String,
    /// Value before the edit.
    pub before: String,
    /// Value after the edit.
    pub after: String,
}

/// One undoable user action; a slider drag is one action however many values it sent.
#[derive(Debug, Clone, PartialEq)]
pub struct Action {
    /// What the user did, for the Edit menu ("ball: box 1 H max").
    pub label: String,
    /// The keys it changed.
    pub changes: Vec<KeyChange>,
    gesture: Option<u64>,
}

/// Undo and redo stacks.
#[derive(Debug, Clone)]
pub struct History {
    undo: VecDeque<Action>,
    redo: Vec<Action>,
    levels: usize,
}

impl Default for History {
    fn default() -> Self {
        Self::new(DEFAULT_LEVELS)
    }
}

impl History {
    /// Empty history keeping at most `levels` undo steps.
    pub fn new(levels: usize) -> Self {
        Self { undo: VecDeque::new(), redo: Vec::new(), levels: levels.max(1) }
    }

    /// Records an edit. Edits with the same `gesture` as the newest action (one drag) merge into
    /// it: each key keeps its first `before` and takes the newest `after`. Clears redo.
    pub fn record(&mut self, label: &str, changes: Vec<KeyChange>, gesture: Option<u64>) {
        self.redo.clear();
        if let Some(last) = self.undo.back_mut()
            && gesture.is_some()
            && last.gesture == gesture
        {
            for c in changes {
                match last.changes.iter_mut().find(|k| k.key == c.key) {
                    Some(k) => k.after = c.after,
                    None => last.changes.push(c),
                }
            }
            last.label = label.to_string();
            return;
        }
        self.undo.push_back(Action { label: label.to_string(), changes, gesture });
        while self.undo.len() > self.levels {
            self.undo.pop_front();
        }
    }

    /// Takes the newest action for undoing; returns the `(key, before)` edits that undo it.
    pub fn undo(&mut self) -> Option<(String, Vec<(String, String)>)> {
        let a = self.undo.pop_back()?;
        let edits = a.changes.iter().map(|c| (c.key.clone(), c.before.clone())).collect();
        let label = a.label.clone();
        self.redo.push(Action { gesture: None, ..a });
        Some((label, edits))
    }

    /// Takes the newest undone action for redoing; returns the `(key, after)` edits.
    pub fn redo(&mut self) -> Option<(String, Vec<(String, String)>)> {
        let a = self.redo.pop()?;
        let edits = a.changes.iter().map(|c| (c.key.clone(), c.after.clone())).collect();
        let label = a.label.clone();
        self.undo.push_back(a);
        Some((label, edits))
    }

    /// The label and `(key, before)` edits Undo would send, without taking the step.
    pub fn peek_undo(&self) -> Option<(String, Vec<(String, String)>)> {
        let a = self.undo.back()?;
        Some((a.label.clone(), a.changes.iter().map(|c| (c.key.clone(), c.before.clone())).collect()))
    }

    /// The label and `(key, after)` edits Redo would send, without taking the step.
    pub fn peek_redo(&self) -> Option<(String, Vec<(String, String)>)> {
        let a = self.redo.last()?;
        Some((a.label.clone(), a.changes.iter().map(|c| (c.key.clone(), c.after.clone())).collect()))
    }

    /// Label of the action Undo would undo.
    pub fn undo_label(&self) -> Option<&str> {
        self.undo.back().map(|a| a.label.as_str())
    }

    /// Label of the action Redo would redo.
    pub fn redo_label(&self) -> Option<&str> {
        self.redo.last().map(|a| a.label.as_str())
    }

    /// Undo steps available.
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }

    /// Redo steps available.
    pub fn redo_len(&self) -> usize {
        self.redo.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn change(key: &str, before: &str, after: &str) -> Vec<KeyChange> {
        vec![KeyChange { key: key.into(), before: before.into(), after: after.into() }]
    }

    #[test]
    fn undo_then_redo_gives_the_exact_values_back() {
        let mut h = History::default();
        h.record("a", change("k", "1", "2"), None);
        h.record("b", change("k", "2", "3"), None);
        assert_eq!(h.undo(), Some(("b".into(), vec![("k".into(), "2".into())])));
        assert_eq!(h.undo(), Some(("a".into(), vec![("k".into(), "1".into())])));
        assert_eq!(h.undo(), None);
        assert_eq!(h.peek_redo(), Some(("a".into(), vec![("k".into(), "2".into())])));
        assert_eq!(h.redo_len(), 2, "peeking takes nothing");
        assert_eq!(h.redo(), Some(("a".into(), vec![("k".into(), "2".into())])));
        assert_eq!(h.redo(), Some(("b".into(), vec![("k".into(), "3".into())])));
        assert_eq!(h.redo(), None);
    }

    #[test]
    fn one_drag_is_one_step_from_its_first_value_to_its_last() {
        let mut h = History::default();
        for v in 1..=30 {
            h.record("drag", change("k", &(v - 1).to_string(), &v.to_string()), Some(7));
        }
        h.record("other", change("j", "a", "b"), Some(8));
        assert_eq!(h.undo_len(), 2);
        h.undo();
        assert_eq!(h.undo(), Some(("drag".into(), vec![("k".into(), "0".into())])));
        assert_eq!(h.redo(), Some(("drag".into(), vec![("k".into(), "30".into())])));
    }

    #[test]
    fn a_new_edit_clears_redo_and_old_steps_fall_off_past_the_limit() {
        let mut h = History::new(50);
        for v in 0..60 {
            h.record("e", change("k", &v.to_string(), &(v + 1).to_string()), None);
        }
        assert_eq!(h.undo_len(), 50);
        h.undo();
        assert_eq!(h.redo_len(), 1);
        h.record("f", change("k", "x", "y"), None);
        assert_eq!(h.redo_len(), 0);
        let mut last = None;
        while let Some((_, e)) = h.undo() {
            last = Some(e);
        }
        assert_eq!(last, Some(vec![("k".into(), "10".into())]), "the oldest 10 steps were dropped");
    }

    #[test]
    fn a_redone_drag_does_not_swallow_the_next_drag() {
        let mut h = History::default();
        h.record("d", change("k", "0", "1"), Some(1));
        h.undo();
        h.redo();
        h.record("d2", change("k", "1", "2"), Some(1));
        assert_eq!(h.undo_len(), 2);
    }
}
