//! What a kind's module needs from the framework, in one import:
//! `use super::prelude::*;`.

pub use serde::{Deserialize, Serialize};
pub use serde_json::{Map, Value, json};
pub use utoipa::ToSchema;

pub use super::figure::{Figure, FigureContext, FigureQuery};
pub use super::kind::{Definition, Job, JobKind, JobSize, TableForm};
pub use super::request::read_request;
pub use crate::control::Control;
pub use crate::jobs::error::{RunError, engine_error};
pub use crate::jobs::inputs::{Inputs, load_model, load_motion};
pub use crate::jobs::split::{ChunkSize, Part, Split};
pub use crate::model::fields::{Invalid, Reader, child};
pub use crate::result::codec::{ResultDoc, StoredResult};
pub use crate::result::error::RenderError;
pub use crate::result::layout::Field;
pub use crate::result::narrowing::Narrowing;
pub use crate::result::table::Table;
pub use crate::store::{ChunkPlan, ChunkRecord};
