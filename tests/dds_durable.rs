//! A transient-local writer keeps its QoS depth: `bag play` publishes 30 messages on a
//! reliable, transient-local, keep-last-10 topic, goes quiet (it stays up for a later
//! message on another topic), and a subscriber that joins after the writer's history was
//! cut back receives the newest 10, oldest first, not the whole backlog.

use livestock_perception::bag::{BagWriter, Qos};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
};
use serde::Deserialize;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "support/process.rs"]
mod process;

const BAG: &str = env!("CARGO_BIN_EXE_bag");
const DOMAIN: u16 = 91;
const SENT: usize = 30;
const DEPTH: usize = 10;

#[derive(Debug, Deserialize)]
struct StringMsg {
    data: String,
}

/// A std_msgs/msg/String payload: CDR header, length with the NUL, bytes, NUL.
fn string_cdr(s: &str) -> Vec<u8> {
    let mut out = vec![0, 1, 0, 0];
    out.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
    out.push(0);
    out
}

/// `SENT` messages "0".."29" on /late/numbers 50 ms apart, then one on /late/end at 12 s
/// (which keeps the player, and the numbers' writer, alive until then).
fn write_bag(path: &std::path::Path) {
    let qos = Qos::reliable()
        .with_transient_local()
        .with_keep_last(DEPTH as u32);
    let mut bag = BagWriter::create(path).expect("bag created");
    let numbers = bag
        .add_topic_with_schema(
            "/late/numbers",
            "std_msgs/msg/String",
            "string data",
            &[qos],
        )
        .expect("topic");
    let end = bag
        .add_topic_with_schema("/late/end", "std_msgs/msg/String", "string data", &[qos])
        .expect("topic");
    let t0 = 1_000_000_000u64;
    for i in 0..SENT {
        let t = t0 + i as u64 * 50_000_000;
        bag.write_raw(numbers, t, t, &string_cdr(&i.to_string()))
            .expect("write");
    }
    let t = t0 + 12_000_000_000;
    bag.write_raw(end, t, t, &string_cdr("end")).expect("write");
    bag.finish().expect("bag finished");
}

#[test]
fn late_transient_local_subscriber_gets_the_depth_newest_last() {
    let dir = std::env::temp_dir().join(format!("lp_durable_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("late.mcap");
    write_bag(&path);
    let started = Instant::now();
    let mut player = Command::new(BAG)
        .args(["play", path.to_str().expect("utf-8 path")])
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bag play starts");
    // The writer drops samples beyond its depth in a cache cleaning every 4 s: join once
    // one has run after the last number (published about 1.5 s after the start).
    std::thread::sleep(Duration::from_millis(6500));
    assert!(
        player.try_wait().expect("wait works").is_none(),
        "bag play ended early: {}",
        process::stderr_text(&mut player)
    );
    let context =
        Context::with_options(ContextOptions::new().domain_id(DOMAIN)).expect("joins the domain");
    let mut node = context
        .new_node(
            NodeName::new("/", "late_joiner").expect("name"),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("node");
    let qos = QosProfile::publisher_default()
        .durability(ros2_client::qos::Durability::TransientLocal)
        .history(ros2_client::qos::History::KeepLast { depth: 100 });
    let topic = node
        .create_topic(
            &Name::new("/late", "numbers").expect("name"),
            MessageTypeName::new("std_msgs", "String"),
            &qos,
        )
        .expect("topic");
    let sub = node
        .create_subscription::<StringMsg>(&topic, Some(qos))
        .expect("subscription");
    let mut got: Vec<String> = Vec::new();
    let mut first_at: Option<Instant> = None;
    let deadline = Instant::now() + Duration::from_secs(4);
    while Instant::now() < deadline && first_at.is_none_or(|t| t.elapsed() < Duration::from_secs(1))
    {
        match sub.take() {
            Ok(Some((m, _))) => {
                first_at.get_or_insert_with(Instant::now);
                got.push(m.data);
            }
            _ => std::thread::sleep(Duration::from_millis(10)),
        }
    }
    let joined_after = started.elapsed();
    let _ = player.kill();
    let _ = player.wait();
    let _ = std::fs::remove_dir_all(&dir);
    let expected: Vec<String> = (SENT - DEPTH..SENT).map(|i| i.to_string()).collect();
    assert_eq!(
        got,
        expected,
        "late joiner ({joined_after:?} after the start) received {} samples",
        got.len()
    );
}
