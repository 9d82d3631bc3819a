//! Why a figure could not be drawn.

use crate::model::fields::Invalid;

#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// A query parameter (size, muscle, alpha, ...) is invalid: 422.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// The rasteriser refused the SVG: a bug here, so 500.
    #[error("could not rasterise the figure: {0}")]
    Raster(String),
}
