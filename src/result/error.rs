//! Why a stored result could not be served.

use std::io;

use super::codec::CodecError;
use crate::model::fields::Invalid;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// The output failed (the client went away).
    #[error("writing the result: {0}")]
    Io(#[from] io::Error),
}
