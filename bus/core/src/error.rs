//! The typed error of every validation (messages, links, the ECU's and the
//! actuator's parameters): a dotted key and why its value is refused.
//! The rig turns it into its one-line bad-input message (`file: key: reason`)
//! without parsing text.

/// A refused value: `key` names it (dotted, e.g. `links.sensors_controller.delay_ms`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct FieldError {
    pub key: String,
    pub reason: String,
}

impl FieldError {
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        FieldError {
            key: key.into(),
            reason: reason.into(),
        }
    }

    /// The same error one table further out: `prefix.key`.
    pub fn under(mut self, prefix: &str) -> Self {
        self.key = format!("{prefix}.{}", self.key);
        self
    }
}
