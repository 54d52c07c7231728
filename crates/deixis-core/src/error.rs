//! Errors of the formats deixis reads. Every variant says where (line, field)
//! and what was expected, so that a user can mend the input by hand.

/// An input file that does not follow its format.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum FormatError {
    /// A line of a JSON Lines file is malformed.
    #[error("line {line}: field `{field}`: {message}")]
    Line {
        /// 1-based line number.
        line: usize,
        /// Dotted path of the offending field (`-` for the whole line).
        field: String,
        /// What was expected and what was found.
        message: String,
    },
    /// A whole file is malformed (camera files, calibration files, empty logs).
    #[error("{what}: {message}")]
    File {
        /// What was being read.
        what: String,
        /// What was expected and what was found.
        message: String,
    },
}

impl FormatError {
    pub(crate) fn line(line: usize, field: impl Into<String>, message: impl Into<String>) -> Self {
        FormatError::Line {
            line,
            field: field.into(),
            message: message.into(),
        }
    }
    pub(crate) fn file(what: impl Into<String>, message: impl Into<String>) -> Self {
        FormatError::File {
            what: what.into(),
            message: message.into(),
        }
    }
}
