//! Detections in the YOLO text layout, one file per image or frame: a line
//! `class cx cy w h [score]` per box, coordinates normalised to the image's
//! width and height (as YOLO's `--save-txt` writes them and as training
//! labels are kept).

use crate::error::FormatError;
use crate::log::WindowBox;

/// One detection, normalised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Class index.
    pub class: u32,
    /// Centre x / width.
    pub cx: f64,
    /// Centre y / height.
    pub cy: f64,
    /// Width / image width.
    pub w: f64,
    /// Height / image height.
    pub h: f64,
    /// Confidence, when written.
    pub score: Option<f64>,
}

/// Parses one YOLO text file. `what` names it in errors.
pub fn parse(text: &str, what: &str) -> Result<Vec<Detection>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        let err = |field: &str, m: String| FormatError::Line {
            line: n,
            field: format!("{what}: {field}"),
            message: m,
        };
        if fields.len() != 5 && fields.len() != 6 {
            return Err(err(
                "-",
                format!("expected `class cx cy w h [score]`, found {} fields", fields.len()),
            ));
        }
        let class: u32 = fields[0]
            .parse()
            .map_err(|_| err("class", format!("expected a class index, found `{}`", fields[0])))?;
        let mut v = [0.0f64; 5];
        for (k, name) in ["cx", "cy", "w", "h", "score"]
            .iter()
            .enumerate()
            .take(fields.len() - 1)
        {
            let x: f64 = fields[k + 1]
                .parse()
                .map_err(|_| err(name, format!("expected a number, found `{}`", fields[k + 1])))?;
            if !x.is_finite() {
                return Err(err(name, "expected a finite number".into()));
            }
            v[k] = x;
        }
        let (cx, cy, w, h) = (v[0], v[1], v[2], v[3]);
        if w <= 0.0 || h <= 0.0 {
            return Err(err(
                if w <= 0.0 { "w" } else { "h" },
                format!("a box needs a positive size, found {w} × {h}"),
            ));
        }
        if !(-0.5..=1.5).contains(&cx) || !(-0.5..=1.5).contains(&cy) || w > 2.0 || h > 2.0 {
            return Err(err("-", "coordinates must be normalised to the image (0 to 1)".into()));
        }
        let score = (fields.len() == 6).then_some(v[4]);
        if let Some(s) = score {
            if !(0.0..=1.0).contains(&s) {
                return Err(err("score", format!("expected a score from 0 to 1, found {s}")));
            }
        }
        out.push(Detection {
            class,
            cx,
            cy,
            w,
            h,
            score,
        });
    }
    Ok(out)
}

impl Detection {
    /// The box in pixels of a `width` × `height` image, clipped to it; `None`
    /// when nothing of it is inside.
    pub fn to_box(&self, width: u32, height: u32) -> Option<WindowBox> {
        let (iw, ih) = (f64::from(width), f64::from(height));
        let x1 = ((self.cx - self.w / 2.0) * iw).max(0.0);
        let x2 = ((self.cx + self.w / 2.0) * iw).min(iw);
        let y1 = ((self.cy - self.h / 2.0) * ih).max(0.0);
        let y2 = ((self.cy + self.h / 2.0) * ih).min(ih);
        (x2 > x1 && y2 > y1).then_some(WindowBox {
            x1,
            y1,
            x2,
            y2,
            score: self.score,
            id: None,
        })
    }
}
