//! Reading back the layout a recording opens with: the blueprint store its
//! last activation command names, as the viewer would apply it. For tests
//! and tools that check what a person will see ([`crate::blueprint`] writes
//! it).

use std::collections::BTreeMap;
use std::io::BufReader;
use std::path::Path;

use rerun::external::arrow::array::Array as _;
use rerun::external::re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, PlotLegend, ScalarAxis, TimeAxis, ViewBlueprint, ViewContents,
};
use rerun::external::re_sdk_types::blueprint::components::{
    Corner2D, IncludedContent, QueryExpression, TimeRange, ViewClass,
};
use rerun::external::re_sdk_types::datatypes::TimeRangeBoundary;
use rerun::log::{Chunk, LogMsg};
use rerun::{ComponentIdentifier, Loggable, StoreKind};

use crate::error::ReadError;

/// One view of the layout.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewLayout {
    /// Blueprint path, `view/<id>`.
    pub path: String,
    /// Its title.
    pub name: String,
    /// View class, e.g. `TimeSeries`.
    pub class: String,
    /// Name of the container (tab or grid) holding it.
    pub container: Option<String>,
    /// Its contents query expressions (entity paths here).
    pub contents: Vec<String>,
    /// `TimeAxis` view range, when both ends are absolute [ns].
    pub window_ns: Option<(i64, i64)>,
    /// `ScalarAxis` range.
    pub y_range: Option<(f64, f64)>,
    /// `PlotLegend` corner.
    pub corner: Option<Corner2D>,
}

/// The last value of `component` in the chunks of one entity.
fn last<C: Loggable>(chunks: &[Chunk], component: ComponentIdentifier) -> Option<Vec<C>> {
    chunks.iter().rev().find_map(|chunk| {
        let list = chunk.components().get_array(component)?;
        let last = list.len().checked_sub(1)?;
        C::from_arrow(&*list.value(last)).ok()
    })
}

/// The views of the active blueprint of the `.rrd` at `path`.
pub fn read_layout(path: impl AsRef<Path>) -> Result<Vec<ViewLayout>, ReadError> {
    let Some(entities) = active_blueprint(path.as_ref())? else {
        return Ok(Vec::new());
    };
    let parent = containers(&entities);
    Ok(entities
        .iter()
        .filter_map(|(entity, chunks)| view(&entities, &parent, entity, chunks))
        .collect())
}

/// Per entity of a blueprint store, its chunks in file order.
type Entities = BTreeMap<String, Vec<Chunk>>;

/// The blueprint store the file's last activation command names, if any.
fn active_blueprint(path: &Path) -> Result<Option<Entities>, ReadError> {
    let file = std::fs::File::open(path).map_err(|source| ReadError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |reason: String| ReadError::NotRrd {
        path: path.to_path_buf(),
        reason,
    };
    let decoder = re_log_encoding::DecoderApp::decode_lazy(BufReader::new(file));
    // Per blueprint store, per entity, its chunks in file order.
    let mut stores: BTreeMap<String, Entities> = BTreeMap::new();
    let mut active = None;
    for msg in decoder {
        match msg.map_err(|e| bad(e.to_string()))? {
            LogMsg::ArrowMsg(store, arrow) if store.kind() == StoreKind::Blueprint => {
                let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| bad(e.to_string()))?;
                stores
                    .entry(format!("{store:?}"))
                    .or_default()
                    .entry(chunk.entity_path().to_string())
                    .or_default()
                    .push(chunk);
            }
            LogMsg::BlueprintActivationCommand(cmd) if cmd.make_active => {
                active = Some(format!("{:?}", cmd.blueprint_id));
            }
            _ => {}
        }
    }
    Ok(active.and_then(|id| stores.remove(&id)))
}

/// The first name of `component` in `chunks`.
fn name_of(chunks: &[Chunk], component: ComponentIdentifier) -> Option<String> {
    last::<rerun::components::Name>(chunks, component)
        .and_then(|v| v.into_iter().next())
        .map(|n| n.to_string())
}

/// Which container holds each child: the child's path → the container's name.
fn containers(entities: &Entities) -> BTreeMap<String, Option<String>> {
    let mut parent = BTreeMap::new();
    for chunks in entities.values() {
        let Some(kids) =
            last::<IncludedContent>(chunks, ContainerBlueprint::descriptor_contents().component)
        else {
            continue;
        };
        let name = name_of(
            chunks,
            ContainerBlueprint::descriptor_display_name().component,
        );
        for kid in kids {
            parent.insert(kid.0.to_string(), name.clone());
        }
    }
    parent
}

/// The view at `entity` (`None`: the entity is no view), with its
/// properties (the `<entity>/<property>` entities) and its container.
fn view(
    entities: &Entities,
    parent: &BTreeMap<String, Option<String>>,
    entity: &str,
    chunks: &[Chunk],
) -> Option<ViewLayout> {
    let class = last::<ViewClass>(
        chunks,
        ViewBlueprint::descriptor_class_identifier().component,
    )
    .and_then(|v| v.into_iter().next())?;
    let prop = |name: &str| {
        entities
            .get(&format!("{entity}/{name}"))
            .map_or(&[][..], |c| &c[..])
    };
    let contents = last::<QueryExpression>(
        prop("ViewContents"),
        ViewContents::descriptor_query().component,
    )
    .unwrap_or_default()
    .into_iter()
    .map(|q| q.to_string())
    .collect();
    let window_ns = last::<TimeRange>(
        prop("TimeAxis"),
        TimeAxis::descriptor_view_range().component,
    )
    .and_then(|v| v.into_iter().next())
    .and_then(|r| match (r.0.start, r.0.end) {
        (TimeRangeBoundary::Absolute(a), TimeRangeBoundary::Absolute(b)) => Some((a.0, b.0)),
        _ => None,
    });
    let y_range = last::<rerun::components::Range1D>(
        prop("ScalarAxis"),
        ScalarAxis::descriptor_range().component,
    )
    .and_then(|v| v.into_iter().next())
    .map(|r| (r.start(), r.end()));
    let corner = last::<Corner2D>(
        prop("PlotLegend"),
        PlotLegend::descriptor_corner().component,
    )
    .and_then(|v| v.into_iter().next());
    let path = entity.trim_start_matches('/').to_owned();
    Some(ViewLayout {
        container: parent
            .get(&path)
            .or_else(|| parent.get(entity))
            .cloned()
            .flatten(),
        name: name_of(chunks, ViewBlueprint::descriptor_display_name().component)
            .unwrap_or_default(),
        class: class.0.to_string(),
        contents,
        window_ns,
        y_range,
        corner,
        path,
    })
}
