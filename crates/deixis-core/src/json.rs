//! Small helpers that pull typed fields out of a parsed JSON object and turn
//! every mismatch into a [`FormatError`] naming the line and the field.

use crate::error::FormatError;
use crate::skeleton::{Skeleton, JOINTS};
use serde_json::{json, Map, Value};

/// Where a value sits: the line and the dotted field path.
#[derive(Clone, Copy)]
pub(crate) struct At<'a> {
    pub line: usize,
    pub field: &'a str,
}

impl At<'_> {
    pub fn err(&self, message: impl Into<String>) -> FormatError {
        FormatError::line(self.line, self.field, message)
    }
}

pub(crate) fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

pub(crate) fn as_object<'v>(v: &'v Value, at: At) -> Result<&'v Map<String, Value>, FormatError> {
    v.as_object()
        .ok_or_else(|| at.err(format!("expected an object, found {}", kind(v))))
}

pub(crate) fn as_array<'v>(v: &'v Value, at: At) -> Result<&'v Vec<Value>, FormatError> {
    v.as_array()
        .ok_or_else(|| at.err(format!("expected an array, found {}", kind(v))))
}

/// A finite number. NaN and infinities cannot be written in JSON, but numbers
/// too large for f64 can, and they are refused here.
pub(crate) fn as_f64(v: &Value, at: At) -> Result<f64, FormatError> {
    let x = match v.as_f64() {
        Some(x) => x,
        // Written as a number, but beyond f64 (1e999).
        None if v.is_number() => return Err(at.err(format!("expected a finite number, found {v}, out of range"))),
        None => return Err(at.err(format!("expected a number, found {}", kind(v)))),
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(at.err("expected a finite number"))
    }
}

pub(crate) fn req<'v>(
    obj: &'v Map<String, Value>,
    key: &str,
    line: usize,
    prefix: &str,
) -> Result<&'v Value, FormatError> {
    obj.get(key)
        .ok_or_else(|| FormatError::line(line, join(prefix, key), "missing required field"))
}

pub(crate) fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

pub(crate) fn req_f64(obj: &Map<String, Value>, key: &str, line: usize, prefix: &str) -> Result<f64, FormatError> {
    let f = join(prefix, key);
    as_f64(req(obj, key, line, prefix)?, At { line, field: &f })
}

pub(crate) fn opt_str(
    obj: &Map<String, Value>,
    key: &str,
    line: usize,
    prefix: &str,
) -> Result<Option<String>, FormatError> {
    match obj.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s.clone())),
        Some(v) => Err(FormatError::line(
            line,
            join(prefix, key),
            format!("expected a string, found {}", kind(v)),
        )),
    }
}

/// Parses a 75-number keypoint array at `field`.
pub(crate) fn parse_keypoints(v: &Value, lineno: usize, field: &str) -> Result<Skeleton, FormatError> {
    let at = At { line: lineno, field };
    let arr = as_array(v, at)?;
    if arr.len() != 3 * JOINTS {
        return Err(at.err(format!(
            "expected 75 numbers (x, y, c for 25 BODY_25 joints), found {}",
            arr.len()
        )));
    }
    let mut flat = [0.0; 3 * JOINTS];
    for (i, x) in arr.iter().enumerate() {
        let f = format!("{field}[{i}]");
        flat[i] = as_f64(
            x,
            At {
                line: lineno,
                field: &f,
            },
        )?;
    }
    Skeleton::from_flat(&flat).map_err(|e| at.err(e.to_string()))
}

/// A skeleton as its 75-number keypoint array (x, y, c per BODY_25 joint;
/// a missing joint is three zeros, as in OpenPose).
pub(crate) fn keypoints_json(s: &Skeleton) -> Value {
    Value::Array(s.to_flat().iter().map(|&x| finite(x)).collect())
}

/// A number as JSON; a non-finite one as null.
pub(crate) fn finite(x: f64) -> Value {
    // Our own writers never hold NaN (it never leaves a function), but a
    // writer must not emit invalid JSON either.
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}
