//! The MCAP recorder: JSON messages with JSON schemas, LZ4-compressed chunks (the `mcap` crate).

use super::messages::{FrameDecoder, SampleMessages, TopicId, topics};
use super::scene::{Geometry, Scene};
use super::{Item, RecorderCounts, Sink};
use crate::bus::BusProfile;
use anyhow::Context;
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

/// Writes the topics of [`topics`] to an MCAP file.
pub struct McapRecorder {
    /// The file, for its errors.
    path: std::path::PathBuf,
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    channels: Vec<u16>,
    sequence: Vec<u32>,
    decoder: FrameDecoder,
    scene: Scene,
    counts: RecorderCounts,
    buf: Vec<u8>,
}

impl McapRecorder {
    /// Creates `path` and writes the schemas and channels; the 3D scene draws a vehicle of
    /// `geometry`.
    pub fn create(path: &Path, profile: &BusProfile, geometry: Geometry) -> anyhow::Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("rollplant ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Lz4))
            .create(BufWriter::new(file))
            .with_context(|| format!("cannot start the MCAP file {}", path.display()))?;
        let mut channels = Vec::new();
        let cannot = || format!("cannot write the MCAP file {}", path.display());
        for t in topics() {
            let schema = writer
                .add_schema(t.schema_name, "jsonschema", &t.schema)
                .with_context(cannot)?;
            channels.push(
                writer
                    .add_channel(schema, t.topic, "json", &BTreeMap::new())
                    .with_context(cannot)?,
            );
        }
        Ok(Self {
            path: path.to_owned(),
            sequence: vec![0; channels.len()],
            writer,
            channels,
            decoder: FrameDecoder::new(profile),
            scene: Scene::new(geometry),
            counts: RecorderCounts::default(),
            buf: Vec::with_capacity(1024),
        })
    }

    fn write(
        &mut self,
        topic: TopicId,
        log_time: u64,
        message: &impl serde::Serialize,
    ) -> Result<(), String> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, message).map_err(|e| e.to_string())?;
        let k = topic as usize;
        self.sequence[k] = self.sequence[k].wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: self.channels[k],
                    sequence: self.sequence[k],
                    log_time,
                    publish_time: log_time,
                },
                &self.buf,
            )
            .map_err(|e| self.error_text(&e))?;
        self.counts.written += 1;
        Ok(())
    }
}

impl Sink for McapRecorder {
    fn record(&mut self, item: &Item) -> Result<(), String> {
        match item {
            Item::Sample {
                log_time_ns,
                sample,
                status,
            } => {
                let m = SampleMessages::of(sample, status);
                self.write(TopicId::State, *log_time_ns, &m.state)?;
                self.write(TopicId::Wheels, *log_time_ns, &m.wheels)?;
                self.write(TopicId::Inputs, *log_time_ns, &m.inputs)?;
                self.write(TopicId::Status, *log_time_ns, &m.status)?;
                let (scene, tf) = self.scene.update(sample, *log_time_ns);
                self.write(TopicId::Tf, *log_time_ns, &tf)?;
                self.write(TopicId::Scene, *log_time_ns, &scene)
            }
            Item::Frame {
                log_time_ns,
                received,
                frame,
            } => {
                let m = self.decoder.message(frame, *received);
                self.write(TopicId::Frames, *log_time_ns, &m)
            }
        }
    }

    fn finish(&mut self) -> Result<(), String> {
        self.writer.finish().map_err(|e| self.error_text(&e))?;
        Ok(())
    }

    fn counts(&self) -> RecorderCounts {
        self.counts.clone()
    }
}

impl McapRecorder {
    /// The file, the error and its causes (the mcap crate's own text leaves out the OS error).
    fn error_text(&self, e: &dyn std::error::Error) -> String {
        error_text(&self.path, e)
    }
}

fn error_text(path: &Path, e: &dyn std::error::Error) -> String {
    let mut text = format!("{}: {e}", path.display());
    let mut source = e.source();
    while let Some(s) = source {
        text = format!("{text}: {s}");
        source = s.source();
    }
    text
}
