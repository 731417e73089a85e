//! An MCAP writer for Foxglove: JSON-encoded messages (`message_encoding = "json"`)
//! with `jsonschema` schemas.
//!
//! Built-in helpers write Foxglove's `foxglove.PointCloud` and
//! `foxglove.SceneUpdate` message shapes (schemas authored here, minimal but
//! consistent with Foxglove's published schemas); [`McapWriter::json`] writes any
//! other JSON message with a caller-supplied schema.
//!
//! Conventions:
//! - one schema and one channel per topic, registered on first use; reusing a
//!   topic with a different schema name is an error;
//! - per-topic message sequence numbers count up from 0;
//! - `log_time = publish_time = t_ns`, and message timestamps are `t_ns` split
//!   into `{sec, nsec}`;
//! - output is deterministic: same calls, same bytes. Chunks are zstd-compressed
//!   single-threaded (multithreaded zstd output can depend on the thread count),
//!   and the header's library string is fixed. The mcap crate writes no
//!   wall-clock time or random values;
//! - the file is written to a temporary file beside `path` and renamed into
//!   place by [`McapWriter::finish`]; dropping the writer without finishing
//!   removes the temporary file.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use base64::Engine as _;
use serde_json::{json, Value};

use super::{temp_path_for, VizError};

/// Schema name Foxglove recognises for point clouds.
pub const POINT_CLOUD_SCHEMA: &str = "foxglove.PointCloud";
/// Schema name Foxglove recognises for 3-D scene entities.
pub const SCENE_UPDATE_SCHEMA: &str = "foxglove.SceneUpdate";

/// Foxglove `NumericType` values (PackedElementField.type).
pub mod numeric_type {
    pub const UINT8: u8 = 1;
    pub const FLOAT32: u8 = 7;
}
/// Foxglove `LineType` values (LinePrimitive.type).
pub mod line_type {
    pub const LINE_STRIP: u8 = 0;
    pub const LINE_LOOP: u8 = 1;
    pub const LINE_LIST: u8 = 2;
}

/// Library string written in the MCAP header (fixed, for reproducible bytes).
const LIBRARY: &str = "kite-core viz";

struct ChannelState {
    id: u16,
    schema_name: String,
    next_sequence: u32,
}

/// MCAP writer over a temporary file; [`finish`](Self::finish) renames it into place.
pub struct McapWriter {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<::mcap::Writer<BufWriter<File>>>,
    channels: BTreeMap<String, ChannelState>,
}

impl std::fmt::Debug for McapWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapWriter").field("path", &self.path).field("topics", &self.channels.keys().collect::<Vec<_>>()).finish()
    }
}

impl McapWriter {
    /// Start writing `path` (via a temporary file in the same directory, which is created if missing).
    pub fn create(path: &Path) -> Result<Self, VizError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).map_err(|e| VizError::io(dir, e))?;
        }
        let tmp = temp_path_for(path);
        let file = File::create(&tmp).map_err(|e| VizError::io(path, e))?;
        let opts = ::mcap::WriteOptions::new().profile("").library(LIBRARY).compression(Some(::mcap::Compression::Zstd)).compression_threads(0);
        match opts.create(BufWriter::new(file)) {
            Ok(w) => Ok(McapWriter { path: path.to_path_buf(), tmp, writer: Some(w), channels: BTreeMap::new() }),
            Err(e) => {
                let _ = fs::remove_file(&tmp);
                Err(VizError::Mcap { path: path.to_path_buf(), source: e })
            }
        }
    }

    /// The final path this writer produces.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A `foxglove.PointCloud` at `t_ns` in `frame_id` (identity pose). Fields are
    /// `x, y, z` as FLOAT32 (stride 12); with `colours` (one RGBA per point) also
    /// `red, green, blue, alpha` as UINT8 (stride 16). Data is little-endian, base64 in JSON.
    pub fn point_cloud(&mut self, topic: &str, t_ns: u64, frame_id: &str, points: &[[f32; 3]], colours: Option<&[[u8; 4]]>) -> Result<(), VizError> {
        if let Some(c) = colours {
            if c.len() != points.len() {
                return Err(VizError::invalid(&self.path, format!("point_cloud on {topic}: {} colours for {} points", c.len(), points.len())));
            }
        }
        let stride: usize = if colours.is_some() { 16 } else { 12 };
        let mut data = Vec::with_capacity(points.len() * stride);
        for (i, p) in points.iter().enumerate() {
            for c in p {
                data.extend_from_slice(&c.to_le_bytes());
            }
            if let Some(c) = colours {
                data.extend_from_slice(&c[i]);
            }
        }
        let mut fields = vec![field("x", 0, numeric_type::FLOAT32), field("y", 4, numeric_type::FLOAT32), field("z", 8, numeric_type::FLOAT32)];
        if colours.is_some() {
            fields.push(field("red", 12, numeric_type::UINT8));
            fields.push(field("green", 13, numeric_type::UINT8));
            fields.push(field("blue", 14, numeric_type::UINT8));
            fields.push(field("alpha", 15, numeric_type::UINT8));
        }
        let msg = json!({
            "timestamp": time(t_ns),
            "frame_id": frame_id,
            "pose": identity_pose(),
            "point_stride": stride,
            "fields": fields,
            "data": base64::engine::general_purpose::STANDARD.encode(&data),
        });
        let schema = point_cloud_schema();
        self.write_json(topic, POINT_CLOUD_SCHEMA, &schema, t_ns, &msg)
    }

    /// A `foxglove.SceneUpdate` with one entity `id` holding one LINE_LIST of
    /// `segments` in one RGBA `colour` (components 0..1). `thickness` is in
    /// metres (`scale_invariant = false`); the entity never expires (zero lifetime).
    #[allow(clippy::too_many_arguments)]
    pub fn lines(
        &mut self,
        topic: &str,
        t_ns: u64,
        frame_id: &str,
        id: &str,
        segments: &[([f32; 3], [f32; 3])],
        colour: [f32; 4],
        thickness: f32,
    ) -> Result<(), VizError> {
        let all_finite =
            segments.iter().all(|(a, b)| a.iter().chain(b).all(|c| c.is_finite())) && colour.iter().all(|c| c.is_finite()) && thickness.is_finite();
        if !all_finite {
            return Err(VizError::invalid(&self.path, format!("lines on {topic}: non-finite value")));
        }
        let points: Vec<Value> = segments.iter().flat_map(|(a, b)| [point3(a), point3(b)]).collect();
        let msg = json!({
            "deletions": [],
            "entities": [{
                "timestamp": time(t_ns),
                "frame_id": frame_id,
                "id": id,
                "lifetime": { "sec": 0, "nsec": 0 },
                "frame_locked": false,
                "metadata": [],
                "arrows": [],
                "cubes": [],
                "spheres": [],
                "cylinders": [],
                "lines": [{
                    "type": line_type::LINE_LIST,
                    "pose": identity_pose(),
                    "thickness": num(thickness),
                    "scale_invariant": false,
                    "points": points,
                    "color": { "r": num(colour[0]), "g": num(colour[1]), "b": num(colour[2]), "a": num(colour[3]) },
                    "colors": [],
                    "indices": [],
                }],
                "triangles": [],
                "texts": [],
                "models": [],
            }],
        });
        let schema = scene_update_schema();
        self.write_json(topic, SCENE_UPDATE_SCHEMA, &schema, t_ns, &msg)
    }

    /// Any JSON message on `topic` with the caller's schema (`schema_json` must be
    /// a JSON Schema document; it is checked to parse and stored verbatim).
    pub fn json(&mut self, topic: &str, schema_name: &str, schema_json: &str, t_ns: u64, message: &Value) -> Result<(), VizError> {
        if !self.channels.contains_key(topic) {
            serde_json::from_str::<Value>(schema_json).map_err(|e| VizError::Json { path: self.path.clone(), source: e })?;
        }
        self.write_json(topic, schema_name, schema_json, t_ns, message)
    }

    fn write_json(&mut self, topic: &str, schema_name: &str, schema_json: &str, t_ns: u64, message: &Value) -> Result<(), VizError> {
        let data = serde_json::to_vec(message).map_err(|e| VizError::Json { path: self.path.clone(), source: e })?;
        let path = self.path.clone();
        let mcap_err = |e| VizError::Mcap { path: path.clone(), source: e };
        let writer = self.writer.as_mut().ok_or_else(|| VizError::invalid(&path, "writer already finished"))?;
        if !self.channels.contains_key(topic) {
            let schema_id = writer.add_schema(schema_name, "jsonschema", schema_json.as_bytes()).map_err(mcap_err)?;
            let id = writer.add_channel(schema_id, topic, "json", &BTreeMap::new()).map_err(mcap_err)?;
            self.channels.insert(topic.to_string(), ChannelState { id, schema_name: schema_name.to_string(), next_sequence: 0 });
        }
        let ch = self.channels.get_mut(topic).expect("registered above");
        if ch.schema_name != schema_name {
            return Err(VizError::invalid(&path, format!("topic {topic} already has schema {}, not {schema_name}", ch.schema_name)));
        }
        let header = ::mcap::records::MessageHeader { channel_id: ch.id, sequence: ch.next_sequence, log_time: t_ns, publish_time: t_ns };
        ch.next_sequence = ch.next_sequence.wrapping_add(1);
        writer.write_to_known_channel(&header, &data).map_err(mcap_err)
    }

    /// Write the summary and footer, flush, fsync and rename into place.
    pub fn finish(mut self) -> Result<(), VizError> {
        let path = self.path.clone();
        let tmp = self.tmp.clone();
        let result = (|| -> Result<(), VizError> {
            let mut writer = self.writer.take().ok_or_else(|| VizError::invalid(&path, "writer already finished"))?;
            writer.finish().map_err(|e| VizError::Mcap { path: path.clone(), source: e })?;
            let buf = writer.into_inner();
            let file = buf.into_inner().map_err(|e| VizError::io(&path, e.into_error()))?;
            file.sync_all().map_err(|e| VizError::io(&path, e))?;
            drop(file);
            fs::rename(&tmp, &path).map_err(|e| VizError::io(&path, e))
        })();
        if result.is_err() {
            let _ = fs::remove_file(&tmp);
        }
        // Drop (below) sees `writer == None` and must not delete the renamed file.
        self.tmp = PathBuf::new();
        result
    }
}

impl Drop for McapWriter {
    fn drop(&mut self) {
        if let Some(w) = self.writer.take() {
            // Unfinished: discard. (mcap's own Drop would finish into the temp file.)
            let mut inner = w.into_inner();
            let _ = inner.flush();
            drop(inner);
        }
        if !self.tmp.as_os_str().is_empty() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

// ---------------------------------------------------------------------------
// Message pieces

fn time(t_ns: u64) -> Value {
    json!({ "sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000 })
}

fn identity_pose() -> Value {
    json!({
        "position": { "x": 0.0, "y": 0.0, "z": 0.0 },
        "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 },
    })
}

fn field(name: &str, offset: u32, ty: u8) -> Value {
    json!({ "name": name, "offset": offset, "type": ty })
}

/// An f32 as the shortest decimal that round-trips (so 0.1f32 is written `0.1`).
fn num(x: f32) -> Value {
    let v: f64 = x.to_string().parse().unwrap_or(x as f64);
    json!(v)
}

fn point3(p: &[f32; 3]) -> Value {
    json!({ "x": num(p[0]), "y": num(p[1]), "z": num(p[2]) })
}

// ---------------------------------------------------------------------------
// Schemas (JSON Schema, internal `$ref`s only, as Foxglove supports)

fn common_defs() -> Value {
    json!({
        "Time": {
            "type": "object",
            "properties": {
                "sec": { "type": "integer", "minimum": 0 },
                "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
            },
            "required": ["sec", "nsec"]
        },
        "Duration": {
            "type": "object",
            "properties": {
                "sec": { "type": "integer" },
                "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
            },
            "required": ["sec", "nsec"]
        },
        "Vector3": {
            "type": "object",
            "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } },
            "required": ["x", "y", "z"]
        },
        "Quaternion": {
            "type": "object",
            "properties": {
                "x": { "type": "number" }, "y": { "type": "number" },
                "z": { "type": "number" }, "w": { "type": "number" }
            },
            "required": ["x", "y", "z", "w"]
        },
        "Pose": {
            "type": "object",
            "properties": {
                "position": { "$ref": "#/$defs/Vector3" },
                "orientation": { "$ref": "#/$defs/Quaternion" }
            },
            "required": ["position", "orientation"]
        },
        "Color": {
            "type": "object",
            "properties": {
                "r": { "type": "number", "minimum": 0, "maximum": 1 },
                "g": { "type": "number", "minimum": 0, "maximum": 1 },
                "b": { "type": "number", "minimum": 0, "maximum": 1 },
                "a": { "type": "number", "minimum": 0, "maximum": 1 }
            },
            "required": ["r", "g", "b", "a"]
        }
    })
}

/// The JSON Schema stored for `foxglove.PointCloud` channels.
pub fn point_cloud_schema() -> String {
    json!({
        "title": POINT_CLOUD_SCHEMA,
        "description": "A collection of N-dimensional points (Foxglove PointCloud)",
        "type": "object",
        "$defs": common_defs(),
        "properties": {
            "timestamp": { "$ref": "#/$defs/Time" },
            "frame_id": { "type": "string" },
            "pose": { "$ref": "#/$defs/Pose" },
            "point_stride": { "type": "integer", "minimum": 0 },
            "fields": {
                "type": "array",
                "items": {
                    "title": "foxglove.PackedElementField",
                    "type": "object",
                    "properties": {
                        "name": { "type": "string" },
                        "offset": { "type": "integer", "minimum": 0 },
                        "type": {
                            "title": "foxglove.NumericType",
                            "oneOf": [
                                { "title": "UNKNOWN", "const": 0 },
                                { "title": "UINT8", "const": 1 },
                                { "title": "INT8", "const": 2 },
                                { "title": "UINT16", "const": 3 },
                                { "title": "INT16", "const": 4 },
                                { "title": "UINT32", "const": 5 },
                                { "title": "INT32", "const": 6 },
                                { "title": "FLOAT32", "const": 7 },
                                { "title": "FLOAT64", "const": 8 }
                            ]
                        }
                    },
                    "required": ["name", "offset", "type"]
                }
            },
            "data": { "type": "string", "contentEncoding": "base64" }
        },
        "required": ["timestamp", "frame_id", "pose", "point_stride", "fields", "data"]
    })
    .to_string()
}

/// The JSON Schema stored for `foxglove.SceneUpdate` channels. Line primitives
/// are fully described; the other primitive arrays (always empty here) are
/// described only as arrays of objects.
pub fn scene_update_schema() -> String {
    let any_objects = json!({ "type": "array", "items": { "type": "object" } });
    let line_type = json!({
        "title": "foxglove.LineType",
        "oneOf": [
            { "title": "LINE_STRIP", "const": line_type::LINE_STRIP },
            { "title": "LINE_LOOP", "const": line_type::LINE_LOOP },
            { "title": "LINE_LIST", "const": line_type::LINE_LIST }
        ]
    });
    let line_primitive = json!({
        "title": "foxglove.LinePrimitive",
        "type": "object",
        "properties": {
            "type": line_type,
            "pose": { "$ref": "#/$defs/Pose" },
            "thickness": { "type": "number" },
            "scale_invariant": { "type": "boolean" },
            "points": { "type": "array", "items": { "$ref": "#/$defs/Vector3" } },
            "color": { "$ref": "#/$defs/Color" },
            "colors": { "type": "array", "items": { "$ref": "#/$defs/Color" } },
            "indices": { "type": "array", "items": { "type": "integer", "minimum": 0 } }
        },
        "required": ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"]
    });
    let key_value = json!({
        "title": "foxglove.KeyValuePair",
        "type": "object",
        "properties": { "key": { "type": "string" }, "value": { "type": "string" } },
        "required": ["key", "value"]
    });
    let entity = json!({
        "title": "foxglove.SceneEntity",
        "type": "object",
        "properties": {
            "timestamp": { "$ref": "#/$defs/Time" },
            "frame_id": { "type": "string" },
            "id": { "type": "string" },
            "lifetime": { "$ref": "#/$defs/Duration" },
            "frame_locked": { "type": "boolean" },
            "metadata": { "type": "array", "items": key_value },
            "arrows": any_objects,
            "cubes": any_objects,
            "spheres": any_objects,
            "cylinders": any_objects,
            "lines": { "type": "array", "items": line_primitive },
            "triangles": any_objects,
            "texts": any_objects,
            "models": any_objects
        },
        "required": [
            "timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata",
            "arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"
        ]
    });
    let deletion = json!({
        "title": "foxglove.SceneEntityDeletion",
        "type": "object",
        "properties": {
            "timestamp": { "$ref": "#/$defs/Time" },
            "type": {
                "title": "foxglove.SceneEntityDeletionType",
                "oneOf": [
                    { "title": "MATCHING_ID", "const": 0 },
                    { "title": "ALL", "const": 1 }
                ]
            },
            "id": { "type": "string" }
        },
        "required": ["timestamp", "type", "id"]
    });
    json!({
        "title": SCENE_UPDATE_SCHEMA,
        "description": "An update to the entities displayed in a 3D scene (Foxglove SceneUpdate)",
        "type": "object",
        "$defs": common_defs(),
        "properties": {
            "deletions": { "type": "array", "items": deletion },
            "entities": { "type": "array", "items": entity }
        },
        "required": ["deletions", "entities"]
    })
    .to_string()
}
