//! What a kind's module needs from the framework, in one import:
//! `use super::prelude::*;`.

pub use serde::{Deserialize, Serialize};
pub use serde_json::{Map, Value, json};
pub use utoipa::ToSchema;

pub use super::figure::Figure;
pub use super::figure::FigureContext;
pub use super::kind::Job;
pub(crate) use super::kind::{Definition, TableForm};
pub use super::kind::{JobKind, JobSize};
pub use super::request::read_request;
pub use crate::control::Control;
pub use crate::jobs::error::RunError;
pub(crate) use crate::jobs::error::engine_error;
pub(crate) use crate::jobs::inputs::load_motion;
pub use crate::jobs::inputs::{Inputs, load_model};
pub use crate::jobs::split::Part;
pub use crate::jobs::split::{ChunkSize, Split};
pub use crate::model::fields::{Invalid, Reader, child};
pub use crate::result::codec::ResultDoc;
pub use crate::result::codec::StoredResult;
pub use crate::result::error::RenderError;
pub use crate::result::layout::Field;
pub use crate::result::narrowing::Narrowing;
pub use crate::result::table::Table;
pub use crate::store::{ChunkPlan, ChunkRecord};
