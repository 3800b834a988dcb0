//! The viewer's channels on a Foxglove SDK [`Context`]: whatever sink the context has (an MCAP
//! file, the live WebSocket server) receives the same messages.

use std::sync::Arc;

use foxglove::messages::{FrameTransforms, Log, SceneUpdate};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use mrm_protocol::events::EventRecord;
use mrm_protocol::record::schema::COMMON_COLUMNS;
use mrm_protocol::record::{JointRecord, RecordSchema, TickRecord};
use plant_sim::PlantSpec;
use serde::Serialize;

use super::ViewerError;
use super::scene::{ArmScene, log_of};

/// Topic of the robot description (a JSON `{"data": URDF}`, the shape of ROS's `std_msgs/String`).
pub const ROBOT_DESCRIPTION_TOPIC: &str = "/robot_description";
/// Schema name of the robot description channel.
pub const ROBOT_DESCRIPTION_SCHEMA: &str = "std_msgs/msg/String";

/// A joint channel's message: tick, time, the record's common fields, its terms by name, its
/// status.
struct JointMessage<'a> {
    tick: u64,
    t: f64,
    terms: &'a [String],
    record: &'a JointRecord,
}

impl Serialize for JointMessage<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(3 + COMMON_COLUMNS.len() + self.terms.len()))?;
        m.serialize_entry("tick", &self.tick)?;
        m.serialize_entry("t", &self.t)?;
        for (name, v) in COMMON_COLUMNS.iter().zip(self.record.common()) {
            m.serialize_entry(name, &v)?;
        }
        for (name, v) in self.terms.iter().zip(self.record.terms.as_slice()) {
            m.serialize_entry(name, v)?;
        }
        m.serialize_entry("status", &self.record.status)?;
        m.end()
    }
}

/// The plant channel's message: the chain's state, arrays in chain order.
#[derive(Serialize)]
struct PlantMessage<'a> {
    tick: u64,
    t: f64,
    joints: &'a [String],
    q: Vec<f64>,
    qd: Vec<f64>,
    tau_applied: Vec<f64>,
    tau_s: Vec<f64>,
    contact_torque: Vec<f64>,
    status: Vec<u32>,
}

impl<'a> PlantMessage<'a> {
    /// A message of every field's type (floats as non-integers, one joint), to derive the
    /// channel's schema from.
    fn example(joints: &'a [String]) -> PlantMessage<'a> {
        PlantMessage {
            tick: 0,
            t: 0.5,
            joints,
            q: vec![0.5],
            qd: vec![0.5],
            tau_applied: vec![0.5],
            tau_s: vec![0.5],
            contact_torque: vec![0.5],
            status: vec![1],
        }
    }
}

/// JSON Schema of a message whose JSON is `example`. The SDK's schemas cover its own message
/// types; these channels carry the run's records, whose fields depend on each joint's
/// controller.
///
/// Only what Foxglove's and Lichtblick's JSON Schema reader accepts: one type name per field
/// (`number`, `integer`, `string`, `boolean`, `object`, `array` with typed items). A type list
/// such as `["number", "null"]` makes them refuse the whole channel (the plots stay empty), so a
/// float field is `number` although a non-finite value is written as `null` (which they read
/// as a gap); a field whose example is `null` or an empty array is left out.
fn schema_of(title: &str, example: &serde_json::Value) -> Schema {
    fn of(v: &serde_json::Value) -> Option<serde_json::Value> {
        Some(match v {
            serde_json::Value::Number(n) if n.is_f64() => serde_json::json!({ "type": "number" }),
            serde_json::Value::Number(_) => serde_json::json!({ "type": "integer" }),
            serde_json::Value::String(_) => serde_json::json!({ "type": "string" }),
            serde_json::Value::Bool(_) => serde_json::json!({ "type": "boolean" }),
            serde_json::Value::Array(a) => serde_json::json!({ "type": "array", "items": of(a.first()?)? }),
            serde_json::Value::Object(m) => {
                let props: serde_json::Map<String, serde_json::Value> =
                    m.iter().filter_map(|(k, v)| Some((k.clone(), of(v)?))).collect();
                serde_json::json!({ "type": "object", "properties": props })
            }
            serde_json::Value::Null => return None,
        })
    }
    let mut s = of(example).unwrap_or_else(|| serde_json::json!({ "type": "object" }));
    s["title"] = serde_json::Value::String(title.into());
    s["$schema"] = serde_json::Value::String("https://json-schema.org/draft/2020-12/schema".into());
    Schema::new(title, "jsonschema", s.to_string().into_bytes())
}

/// Every channel of a run (docs/outputs.md, "Viewers"), and the scene they are drawn from.
pub struct ViewerChannels {
    joints: Vec<(usize, Arc<RawChannel>)>,
    plant: Arc<RawChannel>,
    events: Arc<RawChannel>,
    description: Arc<RawChannel>,
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    log: Channel<Log>,
    arm: ArmScene,
    names: Vec<String>,
    terms: Vec<Vec<String>>,
    urdf: String,
    buf: Vec<u8>,
    q: Vec<f64>,
}

fn raw(ctx: &Arc<Context>, topic: &str, schema: Schema) -> Result<Arc<RawChannel>, ViewerError> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(schema)
        .build_raw()
        .map_err(|e| ViewerError::Channel { topic: topic.to_string(), message: e.to_string() })
}

impl ViewerChannels {
    /// The channels of a run with this plant, record schema and joint names, on `ctx`; the
    /// joint channels of `joints` only (every joint's pose is on `/tf` regardless: a pose needs
    /// the whole chain).
    pub fn new(
        ctx: &Arc<Context>,
        plant: &PlantSpec,
        names: &[String],
        schema: &RecordSchema,
        joints: &[usize],
    ) -> Result<ViewerChannels, ViewerError> {
        let arm = ArmScene::new(plant).map_err(ViewerError::Model)?;
        let mut joint_channels = Vec::with_capacity(joints.len());
        for &j in joints {
            let terms = &schema.terms[j];
            let example =
                JointRecord { status: 1, terms: mrm_protocol::record::TermValues::zeros(terms.len()), ..Default::default() };
            let value = serde_json::to_value(JointMessage { tick: 0, t: 0.5, terms, record: &example }).unwrap_or_default();
            joint_channels.push((j, raw(ctx, &format!("/joint/{}", names[j]), schema_of("mrm.JointRecord", &value))?));
        }
        let plant_schema = schema_of("mrm.PlantState", &serde_json::to_value(PlantMessage::example(names)).unwrap_or_default());
        let event_schema = serde_json::json!({
            "title": "mrm.Event",
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "type": "object",
            "description": "One line of events.jsonl (docs/outputs.md)",
        });
        let description_schema = serde_json::json!({
            "title": ROBOT_DESCRIPTION_SCHEMA,
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "type": "object",
            "properties": { "data": { "type": "string", "description": "URDF" } },
        });
        let tf = ChannelBuilder::new("/tf").context(ctx).build::<FrameTransforms>();
        let scene = ChannelBuilder::new("/scene").context(ctx).build::<SceneUpdate>();
        let log = ChannelBuilder::new("/log").context(ctx).build::<Log>();
        Ok(ViewerChannels {
            joints: joint_channels,
            plant: raw(ctx, "/plant", plant_schema)?,
            events: raw(ctx, "/events", Schema::new("mrm.Event", "jsonschema", event_schema.to_string().into_bytes()))?,
            description: raw(
                ctx,
                ROBOT_DESCRIPTION_TOPIC,
                Schema::new(ROBOT_DESCRIPTION_SCHEMA, "jsonschema", description_schema.to_string().into_bytes()),
            )?,
            tf,
            scene,
            log,
            urdf: super::robot_description::urdf_of(&plant.model),
            arm,
            names: names.to_vec(),
            terms: schema.terms.clone(),
            buf: Vec::with_capacity(4096),
            q: vec![0.0; plant.model.dof()],
        })
    }

    /// The robot description (URDF) the channels carry.
    pub fn urdf(&self) -> &str {
        &self.urdf
    }

    /// The robot description and the obstacles, stamped `time_ns` (sent once, at the start).
    pub fn publish_description(&mut self, time_ns: u64) {
        let meta = || PartialMetadata::with_log_time(time_ns);
        self.buf.clear();
        if serde_json::to_writer(&mut self.buf, &serde_json::json!({ "data": self.urdf })).is_ok() {
            self.description.log_with_meta(&self.buf, meta());
        }
        if self.arm.has_obstacles() {
            self.scene.log_with_meta(&self.arm.obstacles(time_ns), meta());
        }
    }

    /// A tick's joint channels and `/plant`.
    pub fn publish_joints(&mut self, rec: &TickRecord, time_ns: u64) {
        for (j, channel) in &self.joints {
            let Some(record) = rec.joints.get(*j) else { continue };
            self.buf.clear();
            let message = JointMessage { tick: rec.tick, t: rec.t, terms: &self.terms[*j], record };
            if serde_json::to_writer(&mut self.buf, &message).is_ok() {
                channel.log_with_meta(&self.buf, PartialMetadata::with_log_time(time_ns));
            }
        }
        let pick = |f: fn(&JointRecord) -> f64| rec.joints.iter().map(f).collect::<Vec<f64>>();
        let plant = PlantMessage {
            tick: rec.tick,
            t: rec.t,
            joints: &self.names,
            q: pick(|r| r.q),
            qd: pick(|r| r.qd),
            tau_applied: pick(|r| r.tau_applied),
            tau_s: pick(|r| r.tau_s),
            contact_torque: pick(|r| r.contact_torque),
            status: rec.joints.iter().map(|r| r.status).collect(),
        };
        self.buf.clear();
        if serde_json::to_writer(&mut self.buf, &plant).is_ok() {
            self.plant.log_with_meta(&self.buf, PartialMetadata::with_log_time(time_ns));
        }
    }

    /// A tick's arm: `/tf`, and `/scene` (the obstacles and the probes in contact) when the run
    /// has obstacles.
    pub fn publish_arm(&mut self, rec: &TickRecord, time_ns: u64) {
        if rec.joints.len() != self.q.len() {
            return;
        }
        for (q, r) in self.q.iter_mut().zip(&rec.joints) {
            *q = r.q;
        }
        self.tf.log_with_meta(&self.arm.transforms(&self.q, time_ns), PartialMetadata::with_log_time(time_ns));
        if self.arm.has_obstacles() {
            // The obstacles ride with every sample: a viewer that seeks, or joins a live run
            // late, shows the scene's last message only (the obstacles were sent once, at the
            // start, and a seek past it drew the arm without them).
            let mut update = self.arm.obstacles(time_ns);
            update.entities.extend(self.arm.contacts(&self.q, time_ns).entities);
            self.scene.log_with_meta(&update, PartialMetadata::with_log_time(time_ns));
        }
    }

    /// An event: its line on `/events`, and on `/log` as a log line.
    pub fn publish_event(&mut self, event: &EventRecord, line: &str, time_ns: u64) {
        self.events.log_with_meta(line.as_bytes(), PartialMetadata::with_log_time(time_ns));
        self.log.log_with_meta(&log_of(event, line, time_ns), PartialMetadata::with_log_time(time_ns));
    }
}

/// Ticks between two samples of the 3D channels at `rate_hz` with a control period of
/// `period_s` (at least 1: every tick at a rate at or above the control rate).
pub fn decimation(rate_hz: f64, period_s: f64) -> u64 {
    ((1.0 / (rate_hz * period_s)).round() as u64).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every `type` in `schema` is one name that Foxglove's JSON Schema reader knows, and every
    /// array says what its items are.
    fn assert_readable(schema: &serde_json::Value, path: &str) {
        let ty = schema["type"].as_str().unwrap_or_else(|| panic!("{path}: type {} is not one name", schema["type"]));
        assert!(["number", "integer", "string", "boolean", "object", "array"].contains(&ty), "{path}: type {ty}");
        if ty == "array" {
            assert_readable(&schema["items"], &format!("{path}[]"));
        }
        if let Some(props) = schema["properties"].as_object() {
            for (k, v) in props {
                assert_readable(v, &format!("{path}.{k}"));
            }
        }
    }

    /// The regression: `"type": ["number", "null"]` on every float made Foxglove and Lichtblick
    /// refuse every joint channel and `/plant` ("Unsupported type"), so no plot showed a curve.
    #[test]
    fn the_json_channels_schemas_use_only_types_foxglove_reads() {
        let terms: Vec<String> = ["wc1", "wa1"].iter().map(|s| s.to_string()).collect();
        let record = JointRecord { status: 1, terms: mrm_protocol::record::TermValues::zeros(2), ..Default::default() };
        let joint = serde_json::to_value(JointMessage { tick: 0, t: 0.5, terms: &terms, record: &record }).unwrap();
        let names = vec!["joint1".to_string()];
        let plant = serde_json::to_value(PlantMessage::example(&names)).unwrap();
        let odd = serde_json::json!({ "x": 0.5, "gone": null, "empty": [], "nested": { "y": [1.5] } });
        for (title, example) in [("mrm.JointRecord", joint), ("mrm.PlantState", plant), ("odd", odd)] {
            let schema = schema_of(title, &example);
            let value: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            assert_readable(&value, title);
            if title == "mrm.JointRecord" {
                for field in ["q", "q_des", "tau_applied", "tau_s", "contact_torque", "wc1", "tick", "status"] {
                    assert!(value["properties"].get(field).is_some(), "{title} lacks {field}");
                }
            }
            if title == "odd" {
                assert!(value["properties"].get("gone").is_none() && value["properties"].get("empty").is_none());
            }
        }
    }
}
