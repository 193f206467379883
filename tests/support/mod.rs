//! Fixtures shared by the integration tests.

pub mod process;

use livestock_perception::bag::BagWriter;
use livestock_perception::msg::{BodySize, Header, Time};
use livestock_perception::node::qos;
use std::path::Path;

/// A bag of `n` cattle BodySize messages `cow-0`, `cow-1`, ... on /barn/body_size,
/// `spacing_ns` apart in log time (withers 1.4 m, the rest unmeasured).
pub fn body_size_bag(path: &Path, n: u32, spacing_ns: u64) {
    let mut w = BagWriter::create(path).expect("creates");
    let h = w
        .add_topic(
            "/barn/body_size",
            "livestock_perception/msg/BodySize",
            &qos::MEASUREMENT,
        )
        .expect("topic");
    for i in 0..n {
        let msg = BodySize {
            header: Header {
                stamp: Time {
                    sec: 100 + i as i32,
                    nanosec: 0,
                },
                frame_id: "ground".into(),
            },
            animal_id: format!("cow-{i}"),
            species: "cattle".into(),
            withers_height_m: 1.4,
            ..BodySize::default()
        };
        w.write(h, 1_000_000_000 + u64::from(i) * spacing_ns, &msg)
            .expect("writes");
    }
    w.finish().expect("finishes");
}
