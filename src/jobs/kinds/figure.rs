//! A kind's figures: each a name, a default size and a drawing of the stored
//! result as SVG (`GET /v1/jobs/{id}/figures/{name}.{svg|png}`), with the
//! query every figure reads and the job's context its heading needs.

use serde::Deserialize;
use serde_json::Value;

use crate::figures::caption::caption;
use crate::figures::svg::Heading;
use crate::model::fields::Invalid;
use crate::result::codec::StoredResult;
use crate::result::error::RenderError;

/// The figure query (`?width=...`): every figure reads the parameters it uses
/// and refuses a bad value of one of them, naming it.
#[derive(Debug, Default, Clone, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FigureQuery {
    /// Width in pixels, 100..=4000 (default per figure; with only one of width and
    /// height given, the other keeps the default aspect ratio).
    pub width: Option<String>,
    /// Height in pixels, 100..=4000.
    pub height: Option<String>,
    /// Sphere maps: `mollweide` (default, equal-area) or `equirectangular`.
    pub projection: Option<String>,
    /// Sphere maps: the longitude in degrees (-180..=180) drawn in the middle, or
    /// `peak` (default): that of the largest c(d), as the dashboard centres them.
    pub centre: Option<String>,
    /// `activation_at_max`: directions where the muscle's alpha = 1 range exceeds
    /// this (0..=1, default 0.05) are hatched as not unique.
    pub hatch_tol: Option<String>,
    /// `bounds`, `activation_at_max`, `bound_curves`: the muscle (required).
    pub muscle: Option<String>,
    /// `bounds`: one alpha of the job (default: every alpha, as in the paper's Figure 4).
    pub alpha: Option<String>,
    /// `velocity_traces`, `velocity_heatmap`, `activation_ranges`, `needed`: comma-separated
    /// muscles (default all).
    pub muscles: Option<String>,
    /// `bound_curves`: index of the direction in the job's result (default 0).
    pub direction: Option<String>,
    /// `sample_*`: index of the task in an `activation_samples` job (default 0).
    pub task: Option<String>,
}

impl FigureQuery {
    /// The figure's size: `?width`/`?height` with `default` for what they leave out.
    pub fn size(&self, default: (u32, u32)) -> Result<(u32, u32), Invalid> {
        crate::figures::size(self.width.as_deref(), self.height.as_deref(), default)
    }
}

/// The job a figure is drawn for: its id, canonical parameters, the names of
/// its inputs, its model's body (while stored) and its kind's caption parts.
pub struct FigureContext {
    pub job_id: String,
    pub params: Value,
    /// (id, name) of the job's stored models and motion.
    pub names: Vec<(String, String)>,
    /// The body of the job's `model`, when it has one and it is still stored.
    pub model: Option<Vec<u8>>,
    /// [`super::kind::JobKind::caption`] of the job's parameters.
    pub(crate) kind_caption: Vec<String>,
}

impl FigureContext {
    /// `title` over the caption line; `count` is the figure's N when the
    /// job's parameters hold none.
    pub(crate) fn heading(&self, title: impl Into<String>, count: Option<String>) -> Heading {
        let name_of = |id: &str| {
            self.names
                .iter()
                .find(|(i, _)| i == id)
                .map(|(_, n)| n.clone())
        };
        Heading {
            title: title.into(),
            caption: caption(
                &self.job_id,
                &self.params,
                &name_of,
                &self.kind_caption,
                count,
            ),
        }
    }
}

/// Draws a figure of size (width, height) pixels as SVG.
pub(crate) type Draw =
    fn(&FigureContext, &StoredResult, &FigureQuery, (u32, u32)) -> Result<String, RenderError>;

/// One figure of a kind.
pub struct Figure {
    /// `GET /v1/jobs/{id}/figures/{name}.svg`.
    pub name: &'static str,
    /// Its size in pixels when the query gives none (it may depend on the
    /// result, e.g. one row per muscle, and on the query).
    pub(crate) default_size: fn(&StoredResult, &FigureQuery) -> (u32, u32),
    pub draw: Draw,
}

impl Figure {
    /// The SVG for `q`: its size from the query and the default, then drawn.
    pub fn svg(
        &self,
        ctx: &FigureContext,
        r: &StoredResult,
        q: &FigureQuery,
    ) -> Result<String, RenderError> {
        let size = q.size((self.default_size)(r, q))?;
        (self.draw)(ctx, r, q, size)
    }
}
