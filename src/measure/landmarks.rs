//! Landmarks from the profiles, and the measurement.

use super::{MeasureError, MeasureParams, Measurement, Species};

/// Measures the animal in `points` (see [`super::measure`]).
pub fn measure_points(
    points: &[[f32; 3]],
    _species: Species,
    _params: &MeasureParams,
) -> Result<Measurement, MeasureError> {
    Err(MeasureError::NoTrunk(format!(
        "measurer not built yet ({} points)",
        points.len()
    )))
}
