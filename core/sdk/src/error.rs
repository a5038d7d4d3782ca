//! The error type plugins return, and how it travels across the ABI.

use thiserror::Error;

/// What kind of failure a plugin reports.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// The plugin's config was rejected (see [`PluginError::key`]).
    Config = 1,
    /// An input from the host was unusable (empty cloud, bad grid …).
    Input = 2,
    /// The plugin failed on its own (device error, numerical failure …).
    Internal = 3,
    /// The plugin panicked; the panic was caught at the ABI boundary.
    Panic = 4,
    /// The call is not supported by this plugin.
    Unsupported = 5,
}

impl ErrorKind {
    /// Decodes a kind from its ABI code (unknown codes become `Internal`).
    pub fn from_code(code: u32) -> Self {
        match code {
            1 => ErrorKind::Config,
            2 => ErrorKind::Input,
            4 => ErrorKind::Panic,
            5 => ErrorKind::Unsupported,
            _ => ErrorKind::Internal,
        }
    }
    /// A lowercase name for messages.
    pub fn name(self) -> &'static str {
        match self {
            ErrorKind::Config => "config error",
            ErrorKind::Input => "bad input",
            ErrorKind::Internal => "error",
            ErrorKind::Panic => "panic",
            ErrorKind::Unsupported => "unsupported",
        }
    }
}

/// An error raised by a plugin.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("{message}")]
pub struct PluginError {
    /// Kind of failure.
    pub kind: ErrorKind,
    /// Human-readable message.
    pub message: String,
    /// For config errors: the offending key, dotted, relative to the plugin's table.
    pub key: Option<String>,
}

/// Result of a plugin call.
pub type PluginResult<T> = Result<T, PluginError>;

impl PluginError {
    /// An internal error with a message.
    pub fn new(message: impl Into<String>) -> Self {
        Self {
            kind: ErrorKind::Internal,
            message: message.into(),
            key: None,
        }
    }
    /// A bad-input error with a message.
    pub fn input(message: impl Into<String>) -> Self {
        Self {
            kind: ErrorKind::Input,
            message: message.into(),
            key: None,
        }
    }
    /// A config error about `key`.
    pub fn config(key: impl Into<String>, message: impl Into<String>) -> Self {
        let key = key.into();
        Self {
            kind: ErrorKind::Config,
            message: message.into(),
            key: (!key.is_empty()).then_some(key),
        }
    }
    /// An "unsupported call" error.
    pub fn unsupported(message: impl Into<String>) -> Self {
        Self {
            kind: ErrorKind::Unsupported,
            message: message.into(),
            key: None,
        }
    }

    /// Converts a TOML deserialisation error, finding the offending key in `text`.
    pub fn from_toml(err: &toml::de::Error, text: &str) -> Self {
        let message = err.message().trim().to_string();
        let key = err
            .span()
            .and_then(|span| key_at(text, span.start))
            .or_else(|| quoted_field(&message))
            .unwrap_or_default();
        PluginError::config(key, message)
    }
}

/// The dotted key whose line contains byte `offset` in a TOML text (best effort).
fn key_at(text: &str, offset: usize) -> Option<String> {
    let mut table = String::new();
    let mut pos = 0;
    for line in text.split_inclusive('\n') {
        let end = pos + line.len();
        let trimmed = line.trim();
        if trimmed.starts_with('[') {
            table = trimmed
                .trim_start_matches('[')
                .trim_end_matches(']')
                .trim()
                .to_string();
        }
        if offset >= pos && offset < end.max(pos + 1) {
            if let Some((k, _)) = trimmed.split_once('=') {
                let k = k.trim().trim_matches('"');
                return Some(if table.is_empty() {
                    k.to_string()
                } else {
                    format!("{table}.{k}")
                });
            }
            return (!table.is_empty()).then_some(table);
        }
        pos = end;
    }
    None
}

/// The first back-quoted word of a serde message ("unknown field `foo`").
fn quoted_field(message: &str) -> Option<String> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    Some(message[start..start + len].to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Cfg {
        a: f64,
        #[serde(default)]
        inner: Inner,
    }
    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        #[serde(default)]
        b: u32,
    }

    #[test]
    fn unknown_key_is_named() {
        let text = "a = 1.0\nbogus = 2\n";
        let err = crate::parse_config::<Cfg>(text).unwrap_err();
        assert_eq!(err.kind, ErrorKind::Config);
        assert_eq!(err.key.as_deref(), Some("bogus"));
        assert!(err.message.contains("bogus"), "{}", err.message);
    }

    #[test]
    fn nested_unknown_key_is_named_with_its_table() {
        let text = "a = 1.0\n[inner]\nb = 1\nzz = 3\n";
        let err = crate::parse_config::<Cfg>(text).unwrap_err();
        assert_eq!(err.key.as_deref(), Some("inner.zz"));
    }

    #[test]
    fn wrong_type_is_named() {
        let text = "a = \"x\"\n";
        let err = crate::parse_config::<Cfg>(text).unwrap_err();
        assert_eq!(err.key.as_deref(), Some("a"));
    }
}
