//! OpenPose's JSON output (`*_keypoints.json`, one file per frame):
//! `{"version": 1.3, "people": [{"pose_keypoints_2d": [75 numbers], …}]}`.
//! Face and hand arrays are ignored; only BODY_25 is read.

use crate::error::FormatError;
use crate::json::{as_array, as_object, parse_keypoints, At};
use crate::skeleton::Skeleton;
use serde_json::Value;

/// Parses one OpenPose JSON file's people. `what` names the file in errors.
pub fn parse_people(text: &str, what: &str) -> Result<Vec<Skeleton>, FormatError> {
    let v: Value = serde_json::from_str(text).map_err(|e| FormatError::file(what, format!("not valid JSON: {e}")))?;
    let wrap = |e: FormatError| match e {
        FormatError::Line { field, message, .. } => FormatError::file(what, format!("field `{field}`: {message}")),
        other => other,
    };
    let o = as_object(&v, At { line: 1, field: "-" }).map_err(wrap)?;
    let people = o
        .get("people")
        .ok_or_else(|| FormatError::file(what, "missing field `people`"))?;
    let mut out = Vec::new();
    for (i, p) in as_array(
        people,
        At {
            line: 1,
            field: "people",
        },
    )
    .map_err(wrap)?
    .iter()
    .enumerate()
    {
        let f = format!("people[{i}]");
        let po = as_object(p, At { line: 1, field: &f }).map_err(wrap)?;
        let kf = format!("{f}.pose_keypoints_2d");
        let k = po
            .get("pose_keypoints_2d")
            .ok_or_else(|| FormatError::file(what, format!("missing field `{kf}`")))?;
        // OpenPose writes an empty array for a person without body keypoints.
        if k.as_array().is_some_and(Vec::is_empty) {
            continue;
        }
        out.push(parse_keypoints(k, 1, &kf).map_err(wrap)?);
    }
    Ok(out)
}
