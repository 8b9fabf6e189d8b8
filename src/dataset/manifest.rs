//! A manifest for any dataset no layout covers: CSV (a header row, then one row per frame) or
//! JSON (an array of rows, or `{"frames": [...]}`). Columns:
//!
//! | column | meaning |
//! |---|---|
//! | `left` (required) | left image |
//! | `id` | the frame's id (default: the left image's stem) |
//! | `right`, `gt`, `sparse`, `lidar`, `calib`, `base` | files, as `--right`, `--gt`, … |
//! | `gt_scale`, `sparse_scale` | PNG map scales (value = raw / scale) |
//! | `gt_kind` | `disparity` or `depth` |
//! | `focal`, `baseline` | px, m (instead of or overriding a calib file) |
//! | `max_disp` | the matcher's disparity range |
//! | `scale` | resize the frame by this factor |
//!
//! Relative paths are relative to the manifest's folder; empty cells are absent.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{stem, Frame};
use crate::scene::{Representation, SceneSpec};
use crate::{Error, Result};

/// One row.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Row {
    #[serde(default)]
    pub id: Option<String>,
    pub left: PathBuf,
    #[serde(default)]
    pub right: Option<PathBuf>,
    #[serde(default)]
    pub gt: Option<PathBuf>,
    #[serde(default)]
    pub gt_scale: Option<f32>,
    #[serde(default)]
    pub gt_kind: Option<Representation>,
    #[serde(default)]
    pub sparse: Option<PathBuf>,
    #[serde(default)]
    pub sparse_scale: Option<f32>,
    #[serde(default)]
    pub lidar: Option<PathBuf>,
    #[serde(default)]
    pub calib: Option<PathBuf>,
    #[serde(default)]
    pub focal: Option<f64>,
    #[serde(default)]
    pub baseline: Option<f64>,
    #[serde(default)]
    pub base: Option<PathBuf>,
    #[serde(default)]
    pub max_disp: Option<u32>,
    #[serde(default)]
    pub scale: Option<f64>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum JsonManifest {
    Rows(Vec<Row>),
    Wrapped { frames: Vec<Row> },
}

impl Row {
    fn frame(self, dir: &Path) -> Frame {
        let at = |p: Option<PathBuf>| p.map(|p| if p.is_absolute() { p } else { dir.join(p) });
        let left = at(Some(self.left)).unwrap_or_default();
        Frame {
            id: self
                .id
                .filter(|i| !i.is_empty())
                .unwrap_or_else(|| stem(&left)),
            spec: SceneSpec {
                right: at(self.right),
                gt: at(self.gt),
                gt_scale: self.gt_scale,
                gt_kind: self.gt_kind.unwrap_or_default(),
                sparse: at(self.sparse),
                sparse_scale: self.sparse_scale,
                lidar: at(self.lidar),
                calib: at(self.calib),
                focal: self.focal,
                baseline: self.baseline,
                base: at(self.base),
                max_disp: self.max_disp,
                scale: self.scale,
                left: Some(left),
                ..Default::default()
            },
        }
    }
}

/// The frames of a manifest file (a bad row is named by its line).
pub fn read(path: &Path) -> Result<Vec<Frame>> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    parse(&bytes, path)
}

/// The frames of manifest bytes: JSON when `path` ends in `.json`, CSV otherwise; relative
/// file names are taken from `path`'s folder.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Vec<Frame>> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let is_json = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    // Each row with where it is (named in errors).
    let rows: Vec<(String, Row)> = if is_json {
        let rows = match serde_json::from_slice::<JsonManifest>(bytes) {
            Ok(JsonManifest::Rows(r)) | Ok(JsonManifest::Wrapped { frames: r }) => r,
            Err(_) => {
                // Untagged enums hide the reason: parse as plain rows for the message.
                let e = serde_json::from_slice::<Vec<Row>>(bytes)
                    .err()
                    .map(|e| e.to_string())
                    .unwrap_or_else(|| "not a manifest".into());
                return Err(Error::format(
                    path,
                    format!("not a JSON manifest (an array of rows or {{\"frames\": [...]}}): {e}"),
                ));
            }
        };
        rows.into_iter()
            .enumerate()
            .map(|(i, r)| (format!("row {}", i + 1), r))
            .collect()
    } else {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(bytes);
        let csv_error = |e: csv::Error| {
            let line = e
                .position()
                .map(|p| format!("line {}: ", p.line()))
                .unwrap_or_default();
            Error::format(path, format!("{line}{e}"))
        };
        let headers = reader.headers().map_err(csv_error)?.clone();
        let mut rows = Vec::new();
        for rec in reader.records() {
            let rec = rec.map_err(csv_error)?;
            let line = rec.position().map_or(0, |p| p.line());
            let row = rec
                .deserialize::<Row>(Some(&headers))
                .map_err(|e| Error::format(path, format!("line {line}: {e}")))?;
            rows.push((format!("line {line}"), row));
        }
        rows
    };
    // Frame ids name each frame's outputs and results: one per row, none empty.
    let mut seen: std::collections::HashMap<String, String> = Default::default();
    let mut frames = Vec::with_capacity(rows.len());
    for (at, row) in rows {
        let f = row.frame(dir);
        if f.id.is_empty() {
            return Err(Error::format(
                path,
                format!("{at}: the frame has no id: give it an `id` (its left image names none)"),
            ));
        }
        if let Some(first) = seen.insert(f.id.clone(), at.clone()) {
            return Err(Error::format(
                path,
                format!(
                    "{at}: frame id '{}' is also the id of {first} (ids name each frame's \
                     outputs): give the rows distinct `id`s",
                    f.id
                ),
            ));
        }
        frames.push(f);
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{open, shared, Kind, Overrides};

    #[test]
    fn csv_and_json_manifests_give_the_same_frames() {
        let d = tempfile::tempdir().unwrap();
        let csv = d.path().join("m.csv");
        std::fs::write(
            &csv,
            "id,left,right,gt,gt_scale,gt_kind,focal,baseline\n\
             # a comment\n\
             a,a/l.png,a/r.png,a/gt.png,4,,700,0.5\n\
             ,b.png,,,,depth,,\n",
        )
        .unwrap();
        let json = d.path().join("m.json");
        std::fs::write(
            &json,
            r#"{"frames": [{"id": "a", "left": "a/l.png", "right": "a/r.png", "gt": "a/gt.png",
                "gt_scale": 4, "focal": 700, "baseline": 0.5},
               {"left": "b.png", "gt_kind": "depth"}]}"#,
        )
        .unwrap();
        let a = read(&csv).unwrap();
        let b = read(&json).unwrap();
        assert_eq!(a, b);
        assert_eq!(a[0].spec.right, Some(d.path().join("a/r.png")));
        assert_eq!(a[0].spec.gt_scale, Some(4.0));
        assert_eq!(a[1].id, "b");
        assert_eq!(a[1].spec.gt_kind, Representation::Depth);
        let ds = open(&csv, None, &Overrides::default()).unwrap();
        assert_eq!((ds.kind, ds.name.as_str()), (Kind::Manifest, "m"));
    }

    #[test]
    fn a_bad_row_is_named_by_line_and_column() {
        let d = tempfile::tempdir().unwrap();
        let csv = d.path().join("m.csv");
        std::fs::write(&csv, "left,gt_scale\nl.png,4\nm.png,four\n").unwrap();
        let e = read(&csv).unwrap_err().to_string();
        assert!(e.contains("m.csv") && e.contains("line 3"), "{e}");
        std::fs::write(&csv, "left,colour\nl.png,red\n").unwrap();
        let e = read(&csv).unwrap_err().to_string();
        assert!(e.contains("colour"), "{e}");
        let json = d.path().join("m.json");
        std::fs::write(&json, r#"[{"right": "r.png"}]"#).unwrap();
        let e = read(&json).unwrap_err().to_string();
        assert!(e.contains("m.json") && e.contains("left"), "{e}");
    }

    /// Found by the fuzzer: a row whose left image has no file name gave a frame without an id.
    /// Two rows with one id (two folders' `im0.png`) would overwrite each other's outputs.
    #[test]
    fn every_frame_gets_its_own_id() {
        let d = tempfile::tempdir().unwrap();
        let csv = d.path().join("m.csv");
        std::fs::write(&csv, "left\na/im0.png\n..\n").unwrap();
        let e = read(&csv).unwrap_err().to_string();
        assert!(
            e.contains("m.csv") && e.contains("line 3") && e.contains("no id"),
            "{e}"
        );
        std::fs::write(&csv, "left\na/im0.png\nb/im0.png\n").unwrap();
        let e = read(&csv).unwrap_err().to_string();
        assert!(
            e.contains("line 3") && e.contains("'im0'") && e.contains("line 2"),
            "{e}"
        );
        std::fs::write(&csv, "id,left\na,a/im0.png\nb,b/im0.png\n").unwrap();
        assert_eq!(read(&csv).unwrap().len(), 2);
        let json = d.path().join("m.json");
        std::fs::write(&json, r#"[{"left": "x/l.png"}, {"left": "y/l.png"}]"#).unwrap();
        let e = read(&json).unwrap_err().to_string();
        assert!(e.contains("row 2") && e.contains("row 1"), "{e}");
    }

    /// The manifest committed for the shared real frames loads every frame.
    #[test]
    fn the_committed_shared_manifest_loads() {
        let m = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/datasets/shared-stereo.csv");
        if shared("kitti2015_000046").is_none() {
            return;
        }
        // Its paths are relative to the clone: a clone elsewhere (the data found through
        // SUPERDENSE_SHARED_DATA) cannot resolve them.
        if !Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/data")
            .exists()
        {
            eprintln!("skipped: the manifest's ../shared/data is not beside this clone");
            return;
        }
        let frames = read(&m).unwrap();
        assert!(frames.len() >= 2);
        for f in &frames {
            crate::scene::load_scene(&f.spec).unwrap_or_else(|e| panic!("{}: {e}", f.id));
        }
    }
}
