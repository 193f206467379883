//! Bags onto DDS and back: `bag play`, `bag record`, and `topic echo`'s subscriber.
//!
//! Playing publishes each message's recorded CDR payload as it is, paced by log time (a
//! player that sends large clouds back to back loses most of them). Recording subscribes
//! to the known message types (see [`crate::msg::any`]) as their publishers appear, and
//! closes a chunk after every message, so a recorder that is killed leaves a file whose
//! complete messages can be salvaged; Ctrl-C or SIGTERM finishes the file properly.

use super::dds::{DdsNode, RawPublisher, Waiter};
use super::log::Logger;
use super::{qos, Shutdown};
use crate::bag::{bag_info, BagReader, BagWriteOptions, BagWriter, Qos, TopicHandle};
use crate::msg::any::{canonical, is_known, AnyMessage};
use crate::msg::{
    shape, BodySize, Detection3DArray, Marker, MarkerArray, ModelCoefficients, PointCloud2,
    RosMessage, TfMessage,
};
use anyhow::{anyhow, bail, Result};
use ros2_client::Subscription;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The QoS a type is recorded or played with when a bag says nothing better.
pub fn default_qos(type_name: &str) -> Qos {
    if canonical(type_name) == PointCloud2::TYPE_NAME {
        qos::CLOUD_OUT
    } else {
        qos::MEASUREMENT
    }
}

/// How to play a bag.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// Speed factor: 2.0 plays twice as fast.
    pub rate: f64,
    pub looped: bool,
    /// Topic renames `from:=to` (absolute names).
    pub remaps: Vec<(String, String)>,
    /// Before the first message, wait up to this long for every topic to have a reader.
    pub wait_for_readers: Option<Duration>,
}

impl Default for PlayOptions {
    fn default() -> Self {
        PlayOptions {
            rate: 1.0,
            looped: false,
            remaps: Vec::new(),
            wait_for_readers: None,
        }
    }
}

/// Plays `bag` onto DDS; returns the number of messages published.
pub fn play(
    dds: &mut DdsNode,
    bag: &Path,
    opts: &PlayOptions,
    log: &Logger,
    shutdown: &Shutdown,
) -> Result<u64> {
    if !(opts.rate > 0.0 && opts.rate.is_finite()) {
        bail!("--rate must be a positive number, got {}", opts.rate);
    }
    let info = bag_info(bag)?;
    let mut pubs: BTreeMap<String, RawPublisher> = BTreeMap::new();
    for t in &info.topics {
        if t.message_encoding != "cdr" {
            log.warn(format!(
                "{}: encoding '{}' is not CDR, skipped",
                t.topic, t.message_encoding
            ));
            continue;
        }
        let out = opts
            .remaps
            .iter()
            .find(|(from, _)| *from == t.topic)
            .map(|(_, to)| to.clone())
            .unwrap_or_else(|| t.topic.clone());
        let mut q = t
            .offered_qos
            .first()
            .copied()
            .unwrap_or_else(|| default_qos(&t.type_name));
        q.depth = q.depth.max(1);
        pubs.insert(t.topic.clone(), dds.raw_publisher(&out, &t.type_name, &q)?);
    }
    if let Some(limit) = opts.wait_for_readers {
        let deadline = Instant::now() + limit;
        loop {
            let waiting: Vec<&str> = pubs
                .values()
                .filter(|p| p.reader_count(dds) == 0)
                .map(|p| p.topic())
                .collect();
            if waiting.is_empty() {
                break;
            }
            if Instant::now() >= deadline {
                log.warn(format!(
                    "no reader on {} after {limit:?}: playing anyway",
                    waiting.join(", ")
                ));
                break;
            }
            if shutdown.wait(Duration::from_millis(20)) {
                return Ok(0);
            }
        }
    }
    let mut sent = 0u64;
    loop {
        let start = Instant::now();
        let mut first: Option<u64> = None;
        for message in BagReader::open(bag)? {
            let message = message?;
            let Some(publisher) = pubs.get(message.topic()) else {
                continue;
            };
            let t0 = *first.get_or_insert(message.log_time_ns);
            let offset = message.log_time_ns.saturating_sub(t0) as f64 / opts.rate;
            let due = start + Duration::from_secs_f64(offset / 1e9);
            let now = Instant::now();
            if due > now && shutdown.wait(due - now) {
                return Ok(sent);
            }
            if shutdown.is_stopped() {
                return Ok(sent);
            }
            match publisher.publish(&message.data) {
                Ok(()) => sent += 1,
                Err(e) => log.warn(format!("{e:#}")),
            }
        }
        if !opts.looped || shutdown.is_stopped() || first.is_none() {
            break;
        }
    }
    // A reliable writer repairs lost fragments only while it lives: stay a moment so
    // that readers can fetch what they missed of the last messages.
    if sent > 0 && !shutdown.is_stopped() {
        shutdown.wait(LINGER);
    }
    Ok(sent)
}

/// How long `play` keeps its writers alive after the last message.
const LINGER: Duration = Duration::from_secs(1);

/// A subscription to one of the known message types.
pub enum AnySubscription {
    PointCloud2(Subscription<PointCloud2>),
    BodySize(Subscription<BodySize>),
    ModelCoefficients(Subscription<ModelCoefficients>),
    MarkerArray(Subscription<MarkerArray>),
    Marker(Subscription<Marker>),
    ShapeMesh(Subscription<shape::Mesh>),
    Detection3DArray(Subscription<Detection3DArray>),
    TfMessage(Subscription<TfMessage>),
}

impl AnySubscription {
    /// Subscribes to `topic` of `type_name` (one of the known types).
    pub fn new(
        dds: &mut DdsNode,
        topic: &str,
        type_name: &str,
        q: &Qos,
    ) -> Result<AnySubscription> {
        Ok(match canonical(type_name).as_str() {
            PointCloud2::TYPE_NAME => {
                AnySubscription::PointCloud2(dds.subscription(topic, PointCloud2::TYPE_NAME, q)?)
            }
            BodySize::TYPE_NAME => {
                AnySubscription::BodySize(dds.subscription(topic, BodySize::TYPE_NAME, q)?)
            }
            ModelCoefficients::TYPE_NAME => AnySubscription::ModelCoefficients(dds.subscription(
                topic,
                ModelCoefficients::TYPE_NAME,
                q,
            )?),
            MarkerArray::TYPE_NAME => {
                AnySubscription::MarkerArray(dds.subscription(topic, MarkerArray::TYPE_NAME, q)?)
            }
            Marker::TYPE_NAME => {
                AnySubscription::Marker(dds.subscription(topic, Marker::TYPE_NAME, q)?)
            }
            shape::Mesh::TYPE_NAME => {
                AnySubscription::ShapeMesh(dds.subscription(topic, shape::Mesh::TYPE_NAME, q)?)
            }
            Detection3DArray::TYPE_NAME => AnySubscription::Detection3DArray(dds.subscription(
                topic,
                Detection3DArray::TYPE_NAME,
                q,
            )?),
            TfMessage::TYPE_NAME => {
                AnySubscription::TfMessage(dds.subscription(topic, TfMessage::TYPE_NAME, q)?)
            }
            other => bail!("cannot subscribe to {topic}: type {other} is not one this tool knows"),
        })
    }

    /// The next received message, if any.
    pub fn take(&self) -> Result<Option<AnyMessage>> {
        let e = |e| anyhow!("{e:?}");
        Ok(match self {
            AnySubscription::PointCloud2(s) => s
                .take()
                .map_err(e)?
                .map(|(m, _)| AnyMessage::PointCloud2(m)),
            AnySubscription::BodySize(s) => {
                s.take().map_err(e)?.map(|(m, _)| AnyMessage::BodySize(m))
            }
            AnySubscription::ModelCoefficients(s) => s
                .take()
                .map_err(e)?
                .map(|(m, _)| AnyMessage::ModelCoefficients(m)),
            AnySubscription::MarkerArray(s) => s
                .take()
                .map_err(e)?
                .map(|(m, _)| AnyMessage::MarkerArray(m)),
            AnySubscription::Marker(s) => s
                .take()
                .map_err(e)?
                .map(|(m, _)| AnyMessage::Marker(Box::new(m))),
            AnySubscription::ShapeMesh(s) => {
                s.take().map_err(e)?.map(|(m, _)| AnyMessage::ShapeMesh(m))
            }
            AnySubscription::Detection3DArray(s) => s
                .take()
                .map_err(e)?
                .map(|(m, _)| AnyMessage::Detection3DArray(m)),
            AnySubscription::TfMessage(s) => {
                s.take().map_err(e)?.map(|(m, _)| AnyMessage::TfMessage(m))
            }
        })
    }

    fn waiter(&mut self) -> Result<Waiter> {
        match self {
            AnySubscription::PointCloud2(s) => Waiter::new(s),
            AnySubscription::BodySize(s) => Waiter::new(s),
            AnySubscription::ModelCoefficients(s) => Waiter::new(s),
            AnySubscription::MarkerArray(s) => Waiter::new(s),
            AnySubscription::Marker(s) => Waiter::new(s),
            AnySubscription::ShapeMesh(s) => Waiter::new(s),
            AnySubscription::Detection3DArray(s) => Waiter::new(s),
            AnySubscription::TfMessage(s) => Waiter::new(s),
        }
    }
}

/// Waits until `topic` is seen on the domain and returns its type, or None at the
/// deadline or on shutdown.
pub fn discover_type(
    dds: &DdsNode,
    topic: &str,
    deadline: Option<Instant>,
    shutdown: &Shutdown,
) -> Option<String> {
    loop {
        if let Some((_, t)) = dds
            .discovered_topics()
            .into_iter()
            .find(|(name, _)| name == topic)
        {
            return Some(t);
        }
        if deadline.is_some_and(|d| Instant::now() >= d) || shutdown.wait(Duration::from_millis(50))
        {
            return None;
        }
    }
}

/// How to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    pub output: PathBuf,
    /// Absolute topic names.
    pub topics: Vec<String>,
    /// Types to use instead of discovering them, by topic.
    pub types: BTreeMap<String, String>,
    /// Stop after this many messages in all (for scripts and tests).
    pub max_messages: Option<u64>,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Records until Ctrl-C/SIGTERM (or `max_messages`), then finishes the bag. Returns the
/// number of messages written.
pub fn record(
    dds: &mut DdsNode,
    opts: &RecordOptions,
    log: &Logger,
    shutdown: &Shutdown,
) -> Result<u64> {
    let mut writer = BagWriter::create_with_options(&opts.output, &BagWriteOptions::default())?;
    let mut pending: Vec<String> = opts.topics.clone();
    let mut subs: Vec<(String, AnySubscription, TopicHandle, Waiter)> = Vec::new();
    let mut written = 0u64;
    let mut next_discovery = Instant::now();
    'outer: while !shutdown.is_stopped() {
        if !pending.is_empty() && Instant::now() >= next_discovery {
            let seen = dds.discovered_topics();
            let mut still = Vec::new();
            for topic in pending.drain(..) {
                let ty = opts.types.get(&topic).cloned().or_else(|| {
                    seen.iter()
                        .find(|(n, _)| *n == topic)
                        .map(|(_, t)| t.clone())
                });
                match ty {
                    Some(ty) if is_known(&ty) => {
                        let q = record_qos(&ty);
                        let mut sub = AnySubscription::new(dds, &topic, &ty, &q)?;
                        let handle =
                            writer.add_topic(&topic, &canonical(&ty), &default_qos(&ty))?;
                        let waiter = sub.waiter()?;
                        log.info(format!("recording {topic} ({})", canonical(&ty)));
                        subs.push((topic, sub, handle, waiter));
                    }
                    Some(ty) => {
                        log.warn(format!(
                            "{topic} has type {ty}, which cannot be recorded: skipped"
                        ));
                    }
                    None => still.push(topic),
                }
            }
            pending = still;
            next_discovery = Instant::now() + Duration::from_millis(100);
        }
        if subs.is_empty() {
            shutdown.wait(Duration::from_millis(50));
            continue;
        }
        let per = Duration::from_millis((50 / subs.len() as u64).max(5));
        for (topic, sub, handle, waiter) in subs.iter_mut() {
            waiter.wait(per);
            while let Some(msg) = sub.take()? {
                let payload = msg.to_cdr()?;
                let t = now_ns();
                writer.write_raw(*handle, t, t, &payload)?;
                writer.flush()?;
                written += 1;
                if opts.max_messages.is_some_and(|m| written >= m) {
                    break 'outer;
                }
                log.debug(format!("{topic}: message {written}"));
            }
        }
    }
    // Drain what already arrived before finishing: nothing received is lost.
    for (_, sub, handle, _) in subs.iter_mut() {
        if opts.max_messages.is_some_and(|m| written >= m) {
            break;
        }
        while let Some(msg) = sub.take()? {
            let t = now_ns();
            writer.write_raw(*handle, t, t, &msg.to_cdr()?)?;
            written += 1;
        }
    }
    writer.finish()?;
    if !pending.is_empty() {
        log.warn(format!("never saw {}", pending.join(", ")));
    }
    Ok(written)
}

/// Subscriber QoS for recording and echoing: clouds best effort (matches any writer),
/// measurements reliable and transient local (gets the latest on joining).
pub fn record_qos(type_name: &str) -> Qos {
    if canonical(type_name) == PointCloud2::TYPE_NAME {
        qos::CLOUD_IN
    } else {
        qos::MEASUREMENT
    }
}

/// Subscribes to `topic` (type discovered unless given) and calls `each` for every
/// message until it returns false, the deadline passes, or shutdown.
pub fn echo(
    dds: &mut DdsNode,
    topic: &str,
    type_name: Option<&str>,
    deadline: Option<Instant>,
    shutdown: &Shutdown,
    mut each: impl FnMut(&AnyMessage) -> bool,
) -> Result<()> {
    let ty = match type_name {
        Some(t) => t.to_string(),
        None => discover_type(dds, topic, deadline, shutdown).ok_or_else(|| {
            anyhow!("topic {topic} was not seen on the domain (give its type with --type)")
        })?,
    };
    let mut sub = AnySubscription::new(dds, topic, &ty, &record_qos(&ty))?;
    let mut waiter = sub.waiter()?;
    while !shutdown.is_stopped() {
        if deadline.is_some_and(|d| Instant::now() >= d) {
            bail!("no message on {topic} before the timeout");
        }
        waiter.wait(Duration::from_millis(50));
        while let Some(msg) = sub.take()? {
            if !each(&msg) {
                return Ok(());
            }
        }
    }
    Ok(())
}
