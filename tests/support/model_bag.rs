//! Input bags for the nodes that take the animal model (measurer, mesher) offline.

use livestock_perception::bag::BagWriter;
use livestock_perception::cloud::Cloud;
use livestock_perception::node::qos;
use std::path::Path;

/// A bag of clouds on /barn/animal/model, 100 ms apart.
pub fn cloud_bag(path: &Path, clouds: &[Cloud]) {
    let mut w = BagWriter::create(path).expect("creates");
    let h = w
        .add_topic(
            "/barn/animal/model",
            "sensor_msgs/msg/PointCloud2",
            &qos::CLOUD_OUT,
        )
        .expect("topic");
    for (i, c) in clouds.iter().enumerate() {
        let t = 1_000_000_000 + i as u64 * 100_000_000;
        let c = c.clone().with_header("ground", t as i64);
        w.write_cloud(h, t, &c).expect("writes");
    }
    w.finish().expect("finishes");
}
