//! The one error type of the core. Errors stay data (what and where) until the
//! Python boundary turns each variant into a named exception.

use std::fmt;

/// Every fallible core function returns this.
pub type Result<T> = std::result::Result<T, Error>;

/// Where a parse error happened: a file (or `<string>`) and a 1-based line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    pub file: String,
    pub line: usize,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file, self.line)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A malformed `.map`/`.scen` file or ASCII map.
    #[error("{loc}: {msg}")]
    Parse { loc: Location, msg: String },
    /// A file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// An impossible configuration (even FOV, more agents than free cells, ...).
    #[error("invalid config: {field} = {value}: {msg}")]
    Config {
        field: String,
        value: String,
        msg: String,
    },
    /// A buffer of the wrong length.
    #[error("buffer `{name}`: expected {expected} elements, got {actual}")]
    Shape {
        name: String,
        expected: usize,
        actual: usize,
    },
    /// A bad value inside a buffer (NaN probability, winner out of range, ...).
    #[error("`{name}`[{index}]: {msg}")]
    Value {
        name: String,
        index: usize,
        msg: String,
    },
    /// A public call made out of order (stepping before intentions were given, ...);
    /// the message says what to call first.
    #[error("{0}")]
    CallOrder(String),
    /// A joint plan that breaks a MAPF rule (see `validate`).
    #[error("infeasible solution: {0}")]
    Infeasible(String),
}

impl Error {
    pub fn parse(file: &str, line: usize, msg: impl Into<String>) -> Self {
        Error::Parse {
            loc: Location {
                file: file.to_string(),
                line,
            },
            msg: msg.into(),
        }
    }

    pub fn config(field: &str, value: impl fmt::Display, msg: impl Into<String>) -> Self {
        Error::Config {
            field: field.to_string(),
            value: value.to_string(),
            msg: msg.into(),
        }
    }

    pub fn value(name: &str, index: usize, msg: impl Into<String>) -> Self {
        Error::Value {
            name: name.to_string(),
            index,
            msg: msg.into(),
        }
    }

    pub fn io(file: &str, source: std::io::Error) -> Self {
        Error::Io {
            file: file.to_string(),
            source,
        }
    }
}

/// Check a buffer length: one-line precondition at the top of buffer-taking functions.
pub fn ensure_len(name: &str, actual: usize, expected: usize) -> Result<()> {
    if actual == expected {
        Ok(())
    } else {
        Err(Error::Shape {
            name: name.to_string(),
            expected,
            actual,
        })
    }
}
