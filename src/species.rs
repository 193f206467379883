//! The animals the pipeline measures, shared by the simulator and the measurer.

use std::fmt;
use std::str::FromStr;

/// The animals the pipeline measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Species {
    Cattle,
    Sheep,
}

impl Species {
    pub const ALL: [Species; 2] = [Species::Cattle, Species::Sheep];

    pub fn name(self) -> &'static str {
        match self {
            Species::Cattle => "cattle",
            Species::Sheep => "sheep",
        }
    }
}

impl fmt::Display for Species {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Species {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Species::ALL
            .into_iter()
            .find(|sp| sp.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| format!("'{s}' is not a species: must be one of cattle, sheep"))
    }
}
