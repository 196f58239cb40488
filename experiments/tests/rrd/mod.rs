//! Reads a `.rrd` file back with Rerun's own decoder: per entity of the recording what
//! it holds (archetypes, rows, timelines, scalar values, classes, image sizes), and the
//! blueprint's views; and the Rerun CLI (`cli`).

pub mod cli;

use std::collections::{BTreeMap, BTreeSet};
use std::io::BufReader;
use std::path::Path;

use re_log_encoding::DecoderApp;
use rerun::StoreKind;
use rerun::external::re_sdk_types::blueprint::archetypes::ViewBlueprint;
use rerun::log::{Chunk, LogMsg};

/// What the file holds for one entity path of the recording (without the leading `/`).
#[derive(Default, Debug)]
pub struct Entity {
    pub rows: usize,
    pub temporal_rows: usize,
    pub archetypes: BTreeSet<String>,
    pub components: BTreeSet<String>,
    pub timelines: BTreeSet<String>,
    /// Largest value per timeline (frames: index; times: nanoseconds).
    pub max_time: BTreeMap<String, i64>,
    /// `Scalars:scalars` per replay (or teach) frame.
    pub scalars: BTreeMap<i64, Vec<f64>>,
    /// `Points2D:class_ids` per frame.
    pub class_ids: BTreeMap<i64, Vec<u16>>,
    /// `EncodedImage:media_type` of every row that has one.
    pub media_types: BTreeSet<String>,
    /// `EncodedImage:blob` per frame.
    pub blobs: BTreeMap<i64, Vec<u8>>,
}

/// One view of the blueprint.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct View {
    /// `2D`, `3D`, `TimeSeries`, `TextLog`, `TextDocument`.
    pub class: String,
    pub name: String,
    pub origin: String,
}

pub struct ReadBack {
    pub entities: BTreeMap<String, Entity>,
    /// Entity paths of the blueprint store (`viewport`, `container/…`, `view/…`, …).
    pub blueprint_entities: BTreeSet<String>,
    pub views: BTreeSet<View>,
    /// Distinct stores of each kind (the SDK may announce a store more than once).
    pub recordings: BTreeSet<String>,
    pub blueprints: BTreeSet<String>,
    /// Blueprint activation commands that make it the default.
    pub default_blueprints: usize,
    pub manifests: usize,
}

fn strings(chunk: &Chunk, component: rerun::ComponentIdentifier) -> Vec<String> {
    chunk
        .iter_slices::<String>(component)
        .flat_map(|row| row.into_iter().map(|s| s.as_str().to_string()))
        .collect()
}

pub fn read_back(path: &Path) -> ReadBack {
    let file = std::fs::File::open(path).unwrap();
    let mut decoder = DecoderApp::decode_eager(BufReader::new(file)).expect("an RRD stream");
    let mut back = ReadBack {
        entities: BTreeMap::new(),
        blueprint_entities: BTreeSet::new(),
        views: BTreeSet::new(),
        recordings: BTreeSet::new(),
        blueprints: BTreeSet::new(),
        default_blueprints: 0,
        manifests: 0,
    };
    let scalars = rerun::Scalars::descriptor_scalars().component;
    let class_ids = rerun::Points2D::descriptor_class_ids().component;
    let blob = rerun::EncodedImage::descriptor_blob().component;
    let media_type = rerun::EncodedImage::descriptor_media_type().component;
    for msg in decoder.by_ref() {
        match msg.expect("every message decodes") {
            LogMsg::SetStoreInfo(info) => match info.info.store_id.kind() {
                StoreKind::Recording => {
                    back.recordings
                        .insert(info.info.store_id.recording_id().to_string());
                }
                StoreKind::Blueprint => {
                    back.blueprints
                        .insert(info.info.store_id.recording_id().to_string());
                }
            },
            LogMsg::ArrowMsg(store, arrow) => {
                let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
                let name = chunk
                    .entity_path()
                    .to_string()
                    .trim_start_matches('/')
                    .to_string();
                if store.kind() == StoreKind::Blueprint {
                    if name.starts_with("view/") {
                        let class = strings(
                            &chunk,
                            ViewBlueprint::descriptor_class_identifier().component,
                        );
                        let names =
                            strings(&chunk, ViewBlueprint::descriptor_display_name().component);
                        let origins =
                            strings(&chunk, ViewBlueprint::descriptor_space_origin().component);
                        for ((class, name), origin) in class.into_iter().zip(names).zip(origins) {
                            back.views.insert(View {
                                class,
                                name,
                                origin,
                            });
                        }
                    }
                    back.blueprint_entities.insert(name);
                    continue;
                }
                let e = back.entities.entry(name).or_default();
                e.rows += chunk.num_rows();
                if !chunk.is_static() {
                    e.temporal_rows += chunk.num_rows();
                }
                for d in chunk.component_descriptors() {
                    if let Some(a) = &d.archetype {
                        e.archetypes.insert(a.short_name().to_string());
                    }
                    e.components.insert(d.component.to_string());
                }
                e.media_types.extend(strings(&chunk, media_type));
                // The frame of each row: on whichever phase's frame timeline it is.
                let mut frames: Option<Vec<i64>> = None;
                for (timeline, column) in chunk.timelines() {
                    e.timelines.insert(timeline.to_string());
                    let max = column.times_raw().iter().copied().max().unwrap_or(0);
                    let m = e.max_time.entry(timeline.to_string()).or_insert(max);
                    *m = (*m).max(max);
                    if timeline.as_str().ends_with("_frame") {
                        frames = Some(column.times_raw().to_vec());
                    }
                }
                if let Some(frames) = frames {
                    for (frame, v) in frames.iter().zip(chunk.iter_slices::<f64>(scalars)) {
                        e.scalars.insert(*frame, v.to_vec());
                    }
                    for (frame, v) in frames.iter().zip(chunk.iter_slices::<u16>(class_ids)) {
                        e.class_ids.insert(*frame, v.to_vec());
                    }
                    for (frame, v) in frames.iter().zip(chunk.iter_slices::<&[u8]>(blob)) {
                        if let Some(bytes) = v.first() {
                            e.blobs.insert(*frame, bytes.to_vec());
                        }
                    }
                }
            }
            LogMsg::BlueprintActivationCommand(cmd) => {
                assert_eq!(cmd.blueprint_id.kind(), StoreKind::Blueprint);
                if cmd.make_default && cmd.make_active {
                    back.default_blueprints += 1;
                }
            }
        }
    }
    back.manifests = decoder
        .rrd_manifests()
        .expect("footer manifests decode")
        .len();
    back
}
