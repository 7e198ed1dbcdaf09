//! A setting out of its range, as every layer reports it: which key, the value it has, and what
//! it must be. The lowest module of the crate: every other one may use it.

/// A setting a component cannot work with. `key` is the setting's dotted name as the component
/// knows it (a scenario prefixes it with its section, see [`InvalidSetting::within`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value}: {message}")]
pub struct InvalidSetting {
    pub key: String,
    /// The value as written or read.
    pub value: String,
    /// What the value must be.
    pub message: String,
}

impl InvalidSetting {
    pub fn new(key: impl Into<String>, value: impl ToString, message: impl Into<String>) -> Self {
        InvalidSetting { key: key.into(), value: value.to_string(), message: message.into() }
    }

    /// The same problem with its key inside `section` (`max_damping` → `robot.joints.max_damping`).
    pub fn within(self, section: &str) -> Self {
        InvalidSetting { key: format!("{section}.{}", self.key), ..self }
    }
}
