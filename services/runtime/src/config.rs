//! Typed TOML configuration: parse once, with `--set dotted.key=value` overrides, and errors that
//! name the file and the key.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use toml::{Table, Value};

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{file}: not valid TOML: {message}")]
    Syntax { file: PathBuf, message: String },
    /// A key is unknown, missing or has the wrong type.
    #[error("{file}: key `{key}`: {message}")]
    Key {
        file: PathBuf,
        key: String,
        message: String,
    },
    /// A `--set` override is not of the form `dotted.key=value`.
    #[error("override {0:?}: expected `dotted.key=value`")]
    BadOverride(String),
    /// A `--set` override descends into a key that is not a table.
    #[error("override {0:?}: `{1}` is not a table")]
    OverrideNotTable(String, String),
    /// The values parse but break a rule of the service (a range, a relation between keys).
    #[error("{file}: key `{key}`: {message}")]
    Invalid {
        file: PathBuf,
        key: String,
        message: String,
    },
}

/// Parses `text` (read from `file`, for messages), applies overrides and deserializes into `T`.
pub fn parse_config<T: DeserializeOwned>(
    file: &Path,
    text: &str,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let mut table: Table = text
        .parse()
        .map_err(|e: toml::de::Error| ConfigError::Syntax {
            file: file.to_owned(),
            message: e.message().to_owned(),
        })?;
    for ov in overrides {
        apply_override(&mut table, ov)?;
    }
    let de = Value::Table(table);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        ConfigError::Key {
            file: file.to_owned(),
            key,
            message: e.inner().to_string(),
        }
    })
}

/// The file name a config read from defaults only is reported under.
pub const DEFAULTS_NAME: &str = "<defaults>";

/// Loads `T` from `file` (or from an empty table when `None`, so every key takes its default),
/// then applies `overrides`.
pub fn load_config<T: DeserializeOwned>(
    file: Option<&Path>,
    overrides: &[String],
) -> Result<T, ConfigError> {
    match file {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                file: path.to_owned(),
                source,
            })?;
            parse_config(path, &text, overrides)
        }
        None => parse_config(Path::new(DEFAULTS_NAME), "", overrides),
    }
}

/// Applies one `dotted.key=value` override; the value is read as TOML (`3`, `true`, `"x"`,
/// `[1, 2]`) and falls back to a plain string (`policy=always`).
pub fn apply_override(table: &mut Table, ov: &str) -> Result<(), ConfigError> {
    let (key, raw) = ov
        .split_once('=')
        .ok_or_else(|| ConfigError::BadOverride(ov.to_owned()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(ConfigError::BadOverride(ov.to_owned()));
    }
    let value = parse_value(raw.trim());
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().expect("split yields at least one part");
    let mut cur = table;
    let mut walked = String::new();
    for part in parts {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
        let entry = cur
            .entry(part.to_owned())
            .or_insert_with(|| Value::Table(Table::new()));
        cur = match entry {
            Value::Table(t) => t,
            // `services.1.restart` addresses an element of an array of tables by index.
            Value::Array(_) => return Err(ConfigError::OverrideNotTable(ov.to_owned(), walked)),
            _ => return Err(ConfigError::OverrideNotTable(ov.to_owned(), walked)),
        };
    }
    cur.insert(last.to_owned(), value);
    Ok(())
}

fn parse_value(raw: &str) -> Value {
    let doc = format!("v = {raw}");
    match doc.parse::<Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| Value::String(raw.to_owned())),
        Err(_) => Value::String(raw.to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        #[serde(default)]
        rate_hz: f64,
    }

    #[derive(Debug, serde::Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        #[serde(default)]
        name: String,
        #[serde(default = "inner_default")]
        inner: Inner,
    }

    fn inner_default() -> Inner {
        Inner { rate_hz: 1.0 }
    }

    #[test]
    fn overrides_replace_file_values_and_create_tables() {
        let c: Cfg = parse_config(
            Path::new("a.toml"),
            "name = \"x\"\n",
            &["inner.rate_hz=30".into(), "name=plain words".into()],
        )
        .unwrap();
        assert_eq!(
            c,
            Cfg {
                name: "plain words".into(),
                inner: Inner { rate_hz: 30.0 }
            }
        );
    }

    #[test]
    fn an_unknown_key_names_the_file_and_the_dotted_key() {
        let err =
            parse_config::<Cfg>(Path::new("svc.toml"), "[inner]\nrate = 3\n", &[]).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("svc.toml"), "{msg}");
        assert!(msg.contains("inner"), "{msg}");
        assert!(msg.contains("unknown field `rate`"), "{msg}");
    }

    #[test]
    fn a_wrongly_typed_value_names_its_key() {
        let err = parse_config::<Cfg>(Path::new("svc.toml"), "[inner]\nrate_hz = \"fast\"\n", &[])
            .unwrap_err();
        match err {
            ConfigError::Key { key, .. } => assert_eq!(key, "inner.rate_hz"),
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn malformed_toml_and_overrides_are_refused() {
        assert!(matches!(
            parse_config::<Cfg>(Path::new("x.toml"), "name = ", &[]),
            Err(ConfigError::Syntax { .. })
        ));
        assert!(matches!(
            parse_config::<Cfg>(Path::new("x.toml"), "", &["novalue".into()]),
            Err(ConfigError::BadOverride(_))
        ));
        assert!(matches!(
            parse_config::<Cfg>(Path::new("x.toml"), "name = \"a\"", &["name.x=1".into()]),
            Err(ConfigError::OverrideNotTable(..))
        ));
    }
}
