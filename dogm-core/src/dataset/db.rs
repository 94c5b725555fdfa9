//! The nuScenes database: the 13 tables of one version, indexed and cross-linked once.
//!
//! [`NuScenes::load`] reads `<dataroot>/<version>/<table>.json` for every table (streaming each
//! file through a buffered reader straight into `Vec<Record>`, no intermediate JSON tree), builds
//! one `token → index` map per table, and resolves every foreign key at load time, so that later
//! lookups cannot fail on a dangling token. Everything wrong with the files is reported as a
//! [`DatasetError`] naming the table, the file, the record token and the field:
//! missing file, invalid JSON (line/column), a record that does not match the schema (its
//! position, token and field), duplicate tokens, dangling foreign keys, NaN / zero quaternions
//! and non-finite translations, a log no map refers to (the devkit needs one).
//!
//! Resolved links are kept as indices into the tables (`usize`, `Option<usize>` for the
//! `prev`/`next` lists whose end is `""`); sensor → ego and ego → global poses are converted to
//! nalgebra isometries once (see [`super::geometry`]).

use std::collections::HashMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, UnitQuaternion};
use serde::de::DeserializeOwned;

use super::geometry::{checked_pose, checked_quaternion, checked_vector};
use super::schema::{
    Attribute, CalibratedSensor, Category, EgoPose, Instance, Log, Map, Record, Sample,
    SampleAnnotation, SampleData, Scene, Sensor, Visibility,
};
use crate::error::DatasetError;

/// One table: its records in file order and a `token → index` map.
#[derive(Debug, Clone)]
pub struct Table<T> {
    records: Vec<T>,
    index: HashMap<String, usize>,
}

impl<T: Record> Table<T> {
    fn new(records: Vec<T>) -> Result<Self, DatasetError> {
        let mut index = HashMap::with_capacity(records.len());
        for (i, r) in records.iter().enumerate() {
            if index.insert(r.token().to_owned(), i).is_some() {
                return Err(DatasetError::DuplicateToken {
                    table: T::TABLE,
                    token: r.token().to_owned(),
                });
            }
        }
        Ok(Table { records, index })
    }

    /// All records, in file order.
    pub fn records(&self) -> &[T] {
        &self.records
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Whether the table has no record.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Index of the record with this token.
    pub fn index_of(&self, token: &str) -> Option<usize> {
        self.index.get(token).copied()
    }

    /// The record with this token.
    pub fn get(&self, token: &str) -> Option<&T> {
        self.index_of(token).map(|i| &self.records[i])
    }

    /// The record with this token, or [`DatasetError::UnknownToken`].
    pub fn require(&self, token: &str) -> Result<&T, DatasetError> {
        self.get(token).ok_or_else(|| DatasetError::UnknownToken {
            table: T::TABLE,
            token: token.to_owned(),
        })
    }

    /// Index of the record with this token, or [`DatasetError::UnknownToken`].
    pub fn require_index(&self, token: &str) -> Result<usize, DatasetError> {
        self.index_of(token)
            .ok_or_else(|| DatasetError::UnknownToken {
                table: T::TABLE,
                token: token.to_owned(),
            })
    }
}

impl<T> std::ops::Index<usize> for Table<T> {
    type Output = T;
    fn index(&self, i: usize) -> &T {
        &self.records[i]
    }
}

/// The raw records of all 13 tables (what [`NuScenes::from_tables`] validates).
#[derive(Debug, Clone, Default)]
pub struct Tables {
    /// `category.json`.
    pub category: Vec<Category>,
    /// `attribute.json`.
    pub attribute: Vec<Attribute>,
    /// `visibility.json`.
    pub visibility: Vec<Visibility>,
    /// `instance.json`.
    pub instance: Vec<Instance>,
    /// `sensor.json`.
    pub sensor: Vec<Sensor>,
    /// `calibrated_sensor.json`.
    pub calibrated_sensor: Vec<CalibratedSensor>,
    /// `ego_pose.json`.
    pub ego_pose: Vec<EgoPose>,
    /// `log.json`.
    pub log: Vec<Log>,
    /// `scene.json`.
    pub scene: Vec<Scene>,
    /// `sample.json`.
    pub sample: Vec<Sample>,
    /// `sample_data.json`.
    pub sample_data: Vec<SampleData>,
    /// `sample_annotation.json`.
    pub sample_annotation: Vec<SampleAnnotation>,
    /// `map.json`.
    pub map: Vec<Map>,
}

impl Tables {
    /// Reads all 13 tables from `<dataroot>/<version>/`.
    pub fn read(dataroot: &Path, version: &str) -> Result<Self, DatasetError> {
        let dir = dataroot.join(version);
        Ok(Tables {
            category: read_table(&dir)?,
            attribute: read_table(&dir)?,
            visibility: read_table(&dir)?,
            instance: read_table(&dir)?,
            sensor: read_table(&dir)?,
            calibrated_sensor: read_table(&dir)?,
            ego_pose: read_table(&dir)?,
            log: read_table(&dir)?,
            scene: read_table(&dir)?,
            sample: read_table(&dir)?,
            sample_data: read_table(&dir)?,
            sample_annotation: read_table(&dir)?,
            map: read_table(&dir)?,
        })
    }
}

/// Reads `<dir>/<T::TABLE>.json` into records; errors name the table, file, record and field.
pub fn read_table<T: DeserializeOwned + Record>(dir: &Path) -> Result<Vec<T>, DatasetError> {
    let path = dir.join(format!("{}.json", T::TABLE));
    let file = open_table::<T>(&path)?;
    let reader = BufReader::with_capacity(1 << 16, file);
    match serde_json::from_reader::<_, Vec<T>>(reader) {
        Ok(v) => Ok(v),
        Err(e) => Err(classify_json_error::<T>(&path, e)),
    }
}

fn open_table<T: Record>(path: &Path) -> Result<File, DatasetError> {
    File::open(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            DatasetError::MissingTable {
                table: T::TABLE,
                path: path.to_path_buf(),
            }
        } else {
            DatasetError::Io {
                path: path.to_path_buf(),
                source,
            }
        }
    })
}

/// Turns a serde_json error into a typed error. Data errors (valid JSON, wrong schema) are
/// located by re-reading the file as untyped JSON — only on this error path — and finding the
/// first record that fails, its token and its field.
fn classify_json_error<T: DeserializeOwned + Record>(
    path: &Path,
    e: serde_json::Error,
) -> DatasetError {
    use serde_json::error::Category as C;
    match e.classify() {
        C::Io => DatasetError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        },
        C::Syntax | C::Eof => DatasetError::InvalidJson {
            table: T::TABLE,
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        },
        C::Data => locate_malformed::<T>(path).unwrap_or_else(|| DatasetError::InvalidJson {
            table: T::TABLE,
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        }),
    }
}

fn locate_malformed<T: DeserializeOwned + Record>(path: &Path) -> Option<DatasetError> {
    let file = File::open(path).ok()?;
    let value: serde_json::Value = serde_json::from_reader(BufReader::new(file)).ok()?;
    let serde_json::Value::Array(records) = value else {
        return Some(DatasetError::MalformedRecord {
            table: T::TABLE,
            path: path.to_path_buf(),
            index: 0,
            token: "<none>".to_owned(),
            field: ".".to_owned(),
            message: "the file must hold a JSON array of records".to_owned(),
        });
    };
    records.iter().enumerate().find_map(|(index, v)| {
        let err = T::deserialize(v).err()?;
        let token = v
            .get("token")
            .and_then(|t| t.as_str())
            .unwrap_or("<none>")
            .to_owned();
        Some(DatasetError::MalformedRecord {
            table: T::TABLE,
            path: path.to_path_buf(),
            index,
            token,
            field: failing_field::<T>(v, &err),
            message: err.to_string(),
        })
    })
}

/// The field a record fails on. serde names missing fields in its message; for a wrong type or
/// value, the record is re-parsed from a pretty-printed copy (one key per line) and the line of
/// the error is mapped back to its key (and array element).
fn failing_field<T: DeserializeOwned>(v: &serde_json::Value, err: &serde_json::Error) -> String {
    let msg = err.to_string();
    if let Some(rest) = msg.strip_prefix("missing field `")
        && let Some(end) = rest.find('`')
    {
        return rest[..end].to_owned();
    }
    let Some(obj) = v.as_object() else {
        return ".".to_owned();
    };
    let Ok(pretty) = serde_json::to_string_pretty(v) else {
        return ".".to_owned();
    };
    let Some(err_line) = serde_json::from_str::<T>(&pretty).err().map(|e| e.line()) else {
        return ".".to_owned();
    };
    let lines: Vec<&str> = pretty.lines().collect();
    for key_line in (0..err_line.min(lines.len())).rev() {
        let line = lines[key_line];
        if let Some(rest) = line.strip_prefix("  \"") {
            let key = rest.split("\":").next().unwrap_or(rest);
            let scalar_array_len = obj
                .get(key)
                .and_then(|x| x.as_array())
                .filter(|a| a.iter().all(|e| !e.is_array() && !e.is_object()))
                .map(Vec::len);
            // `err_line` is 1-based, `key_line` 0-based: elements start on the next line.
            return match scalar_array_len {
                Some(len) if err_line > key_line + 1 && err_line - key_line - 2 < len => {
                    format!("{key}[{}]", err_line - key_line - 2)
                }
                _ => key.to_owned(),
            };
        }
    }
    ".".to_owned()
}

/// Resolved links of an `instance` record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InstanceLinks {
    /// → category.
    pub category: usize,
    /// → sample_annotation.
    pub first_annotation: usize,
    /// → sample_annotation.
    pub last_annotation: usize,
}

/// Resolved links of a `scene` record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneLinks {
    /// → log.
    pub log: usize,
    /// → sample.
    pub first_sample: usize,
    /// → sample.
    pub last_sample: usize,
}

/// Resolved links of a `sample` record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleLinks {
    /// → scene.
    pub scene: usize,
    /// → previous sample (`None` for `""`).
    pub prev: Option<usize>,
    /// → next sample (`None` for `""`).
    pub next: Option<usize>,
}

/// Resolved links of a `sample_data` record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleDataLinks {
    /// → sample.
    pub sample: usize,
    /// → ego_pose.
    pub ego_pose: usize,
    /// → calibrated_sensor.
    pub calibrated_sensor: usize,
    /// → sensor (through calibrated_sensor).
    pub sensor: usize,
    /// → previous sample_data of the same sensor (`None` for `""`).
    pub prev: Option<usize>,
    /// → next sample_data of the same sensor (`None` for `""`).
    pub next: Option<usize>,
}

/// Resolved links of a `sample_annotation` record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AnnotationLinks {
    /// → sample.
    pub sample: usize,
    /// → instance.
    pub instance: usize,
    /// → category (through instance).
    pub category: usize,
    /// → visibility.
    pub visibility: usize,
    /// → attributes.
    pub attributes: Vec<usize>,
    /// → previous annotation of the instance (`None` for `""`).
    pub prev: Option<usize>,
    /// → next annotation of the instance (`None` for `""`).
    pub next: Option<usize>,
}

/// A loaded, validated nuScenes version.
#[derive(Debug, Clone)]
pub struct NuScenes {
    dataroot: PathBuf,
    version: String,
    category: Table<Category>,
    attribute: Table<Attribute>,
    visibility: Table<Visibility>,
    instance: Table<Instance>,
    sensor: Table<Sensor>,
    calibrated_sensor: Table<CalibratedSensor>,
    ego_pose: Table<EgoPose>,
    log: Table<Log>,
    scene: Table<Scene>,
    sample: Table<Sample>,
    sample_data: Table<SampleData>,
    sample_annotation: Table<SampleAnnotation>,
    map: Table<Map>,

    instance_links: Vec<InstanceLinks>,
    calibrated_sensor_sensor: Vec<usize>,
    log_map: Vec<usize>,
    map_logs: Vec<Vec<usize>>,
    scene_links: Vec<SceneLinks>,
    sample_links: Vec<SampleLinks>,
    sample_data_links: Vec<SampleDataLinks>,
    annotation_links: Vec<AnnotationLinks>,

    ego_from_sensor: Vec<Isometry3<f64>>,
    global_from_ego: Vec<Isometry3<f64>>,
    annotation_rotation: Vec<UnitQuaternion<f64>>,

    sample_annotations: Vec<Vec<usize>>,
    sample_keyframes: Vec<Vec<usize>>,
    scene_by_name: HashMap<String, usize>,
}

/// Resolves a required foreign key.
fn link<T: Record>(
    target: &Table<T>,
    table: &'static str,
    token: &str,
    field: &'static str,
    value: &str,
) -> Result<usize, DatasetError> {
    target
        .index_of(value)
        .ok_or_else(|| DatasetError::DanglingToken {
            table,
            token: token.to_owned(),
            field,
            target_table: T::TABLE,
            target: value.to_owned(),
        })
}

/// Resolves a `prev`/`next` pointer (`""` = none).
fn opt_link<T: Record>(
    target: &Table<T>,
    table: &'static str,
    token: &str,
    field: &'static str,
    value: &str,
) -> Result<Option<usize>, DatasetError> {
    if value.is_empty() {
        Ok(None)
    } else {
        link(target, table, token, field, value).map(Some)
    }
}

impl NuScenes {
    /// Loads `<dataroot>/<version>/*.json` (all 13 tables) and validates them.
    pub fn load(dataroot: &Path, version: &str) -> Result<Self, DatasetError> {
        let tables = Tables::read(dataroot, version)?;
        Self::from_tables(dataroot, version, tables)
    }

    /// Indexes and cross-links tables already in memory (same checks as [`NuScenes::load`]).
    pub fn from_tables(dataroot: &Path, version: &str, t: Tables) -> Result<Self, DatasetError> {
        let category = Table::new(t.category)?;
        let attribute = Table::new(t.attribute)?;
        let visibility = Table::new(t.visibility)?;
        let instance = Table::new(t.instance)?;
        let sensor = Table::new(t.sensor)?;
        let calibrated_sensor = Table::new(t.calibrated_sensor)?;
        let ego_pose = Table::new(t.ego_pose)?;
        let log = Table::new(t.log)?;
        let scene = Table::new(t.scene)?;
        let sample = Table::new(t.sample)?;
        let sample_data = Table::new(t.sample_data)?;
        let sample_annotation = Table::new(t.sample_annotation)?;
        let map = Table::new(t.map)?;

        let instance_links = instance
            .records()
            .iter()
            .map(|r| {
                let tb = "instance";
                Ok(InstanceLinks {
                    category: link(&category, tb, &r.token, "category_token", &r.category_token)?,
                    first_annotation: link(
                        &sample_annotation,
                        tb,
                        &r.token,
                        "first_annotation_token",
                        &r.first_annotation_token,
                    )?,
                    last_annotation: link(
                        &sample_annotation,
                        tb,
                        &r.token,
                        "last_annotation_token",
                        &r.last_annotation_token,
                    )?,
                })
            })
            .collect::<Result<Vec<_>, DatasetError>>()?;

        let calibrated_sensor_sensor = calibrated_sensor
            .records()
            .iter()
            .map(|r| {
                link(
                    &sensor,
                    "calibrated_sensor",
                    &r.token,
                    "sensor_token",
                    &r.sensor_token,
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let ego_from_sensor = calibrated_sensor
            .records()
            .iter()
            .map(|r| checked_pose("calibrated_sensor", &r.token, r.translation, r.rotation))
            .collect::<Result<Vec<_>, _>>()?;
        let global_from_ego = ego_pose
            .records()
            .iter()
            .map(|r| checked_pose("ego_pose", &r.token, r.translation, r.rotation))
            .collect::<Result<Vec<_>, _>>()?;

        let map_logs = map
            .records()
            .iter()
            .map(|r| {
                r.log_tokens
                    .iter()
                    .map(|l| link(&log, "map", &r.token, "log_tokens", l))
                    .collect::<Result<Vec<_>, _>>()
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut log_map = vec![usize::MAX; log.len()];
        for (m, logs) in map_logs.iter().enumerate() {
            for &l in logs {
                log_map[l] = m;
            }
        }
        if let Some(l) = log_map.iter().position(|&m| m == usize::MAX) {
            return Err(DatasetError::Inconsistent {
                table: "log",
                token: log[l].token.clone(),
                message: "no map record lists this log in its log_tokens (the devkit requires one)"
                    .to_owned(),
            });
        }

        let scene_links = scene
            .records()
            .iter()
            .map(|r| {
                let tb = "scene";
                Ok(SceneLinks {
                    log: link(&log, tb, &r.token, "log_token", &r.log_token)?,
                    first_sample: link(
                        &sample,
                        tb,
                        &r.token,
                        "first_sample_token",
                        &r.first_sample_token,
                    )?,
                    last_sample: link(
                        &sample,
                        tb,
                        &r.token,
                        "last_sample_token",
                        &r.last_sample_token,
                    )?,
                })
            })
            .collect::<Result<Vec<_>, DatasetError>>()?;

        let sample_links = sample
            .records()
            .iter()
            .map(|r| {
                let tb = "sample";
                Ok(SampleLinks {
                    scene: link(&scene, tb, &r.token, "scene_token", &r.scene_token)?,
                    prev: opt_link(&sample, tb, &r.token, "prev", &r.prev)?,
                    next: opt_link(&sample, tb, &r.token, "next", &r.next)?,
                })
            })
            .collect::<Result<Vec<_>, DatasetError>>()?;

        let sample_data_links = sample_data
            .records()
            .iter()
            .map(|r| {
                let tb = "sample_data";
                let cs = link(
                    &calibrated_sensor,
                    tb,
                    &r.token,
                    "calibrated_sensor_token",
                    &r.calibrated_sensor_token,
                )?;
                Ok(SampleDataLinks {
                    sample: link(&sample, tb, &r.token, "sample_token", &r.sample_token)?,
                    ego_pose: link(&ego_pose, tb, &r.token, "ego_pose_token", &r.ego_pose_token)?,
                    calibrated_sensor: cs,
                    sensor: calibrated_sensor_sensor[cs],
                    prev: opt_link(&sample_data, tb, &r.token, "prev", &r.prev)?,
                    next: opt_link(&sample_data, tb, &r.token, "next", &r.next)?,
                })
            })
            .collect::<Result<Vec<_>, DatasetError>>()?;

        let annotation_links = sample_annotation
            .records()
            .iter()
            .map(|r| {
                let tb = "sample_annotation";
                let inst = link(&instance, tb, &r.token, "instance_token", &r.instance_token)?;
                Ok(AnnotationLinks {
                    sample: link(&sample, tb, &r.token, "sample_token", &r.sample_token)?,
                    instance: inst,
                    category: instance_links[inst].category,
                    visibility: link(
                        &visibility,
                        tb,
                        &r.token,
                        "visibility_token",
                        &r.visibility_token,
                    )?,
                    attributes: r
                        .attribute_tokens
                        .iter()
                        .map(|a| link(&attribute, tb, &r.token, "attribute_tokens", a))
                        .collect::<Result<Vec<_>, _>>()?,
                    prev: opt_link(&sample_annotation, tb, &r.token, "prev", &r.prev)?,
                    next: opt_link(&sample_annotation, tb, &r.token, "next", &r.next)?,
                })
            })
            .collect::<Result<Vec<_>, DatasetError>>()?;
        let annotation_rotation = sample_annotation
            .records()
            .iter()
            .map(|r| {
                let tb = "sample_annotation";
                checked_vector(tb, &r.token, "translation", r.translation)?;
                checked_vector(tb, &r.token, "size", r.size)?;
                checked_quaternion(tb, &r.token, "rotation", r.rotation)
            })
            .collect::<Result<Vec<_>, _>>()?;

        let mut sample_annotations = vec![Vec::new(); sample.len()];
        for (i, l) in annotation_links.iter().enumerate() {
            sample_annotations[l.sample].push(i);
        }
        let mut sample_keyframes = vec![Vec::new(); sample.len()];
        for (i, (r, l)) in sample_data
            .records()
            .iter()
            .zip(&sample_data_links)
            .enumerate()
        {
            if r.is_key_frame {
                sample_keyframes[l.sample].push(i);
            }
        }
        let mut scene_by_name = HashMap::with_capacity(scene.len());
        for (i, s) in scene.records().iter().enumerate() {
            if scene_by_name.insert(s.name.clone(), i).is_some() {
                return Err(DatasetError::Inconsistent {
                    table: "scene",
                    token: s.token.clone(),
                    message: format!("scene name {:?} is used by more than one scene", s.name),
                });
            }
        }

        Ok(NuScenes {
            dataroot: dataroot.to_path_buf(),
            version: version.to_owned(),
            category,
            attribute,
            visibility,
            instance,
            sensor,
            calibrated_sensor,
            ego_pose,
            log,
            scene,
            sample,
            sample_data,
            sample_annotation,
            map,
            instance_links,
            calibrated_sensor_sensor,
            log_map,
            map_logs,
            scene_links,
            sample_links,
            sample_data_links,
            annotation_links,
            ego_from_sensor,
            global_from_ego,
            annotation_rotation,
            sample_annotations,
            sample_keyframes,
            scene_by_name,
        })
    }

    /// The dataroot this version was loaded from.
    pub fn dataroot(&self) -> &Path {
        &self.dataroot
    }

    /// The version name (folder), e.g. `v1.0-mini`, `v1.0-synthetic-mini`.
    pub fn version(&self) -> &str {
        &self.version
    }

    /// `category` table.
    pub fn category(&self) -> &Table<Category> {
        &self.category
    }
    /// `attribute` table.
    pub fn attribute(&self) -> &Table<Attribute> {
        &self.attribute
    }
    /// `visibility` table.
    pub fn visibility(&self) -> &Table<Visibility> {
        &self.visibility
    }
    /// `instance` table.
    pub fn instance(&self) -> &Table<Instance> {
        &self.instance
    }
    /// `sensor` table.
    pub fn sensor(&self) -> &Table<Sensor> {
        &self.sensor
    }
    /// `calibrated_sensor` table.
    pub fn calibrated_sensor(&self) -> &Table<CalibratedSensor> {
        &self.calibrated_sensor
    }
    /// `ego_pose` table.
    pub fn ego_pose(&self) -> &Table<EgoPose> {
        &self.ego_pose
    }
    /// `log` table.
    pub fn log(&self) -> &Table<Log> {
        &self.log
    }
    /// `scene` table.
    pub fn scene(&self) -> &Table<Scene> {
        &self.scene
    }
    /// `sample` table.
    pub fn sample(&self) -> &Table<Sample> {
        &self.sample
    }
    /// `sample_data` table.
    pub fn sample_data(&self) -> &Table<SampleData> {
        &self.sample_data
    }
    /// `sample_annotation` table.
    pub fn sample_annotation(&self) -> &Table<SampleAnnotation> {
        &self.sample_annotation
    }
    /// `map` table.
    pub fn map(&self) -> &Table<Map> {
        &self.map
    }

    /// Links of instance `i`.
    pub fn instance_links(&self, i: usize) -> &InstanceLinks {
        &self.instance_links[i]
    }
    /// Sensor index of calibrated_sensor `i`.
    pub fn calibrated_sensor_sensor(&self, i: usize) -> usize {
        self.calibrated_sensor_sensor[i]
    }
    /// Map index of log `i`.
    pub fn log_map(&self, i: usize) -> usize {
        self.log_map[i]
    }
    /// Log indices of map `i`.
    pub fn map_logs(&self, i: usize) -> &[usize] {
        &self.map_logs[i]
    }
    /// Links of scene `i`.
    pub fn scene_links(&self, i: usize) -> &SceneLinks {
        &self.scene_links[i]
    }
    /// Links of sample `i`.
    pub fn sample_links(&self, i: usize) -> &SampleLinks {
        &self.sample_links[i]
    }
    /// Links of sample_data `i`.
    pub fn sample_data_links(&self, i: usize) -> &SampleDataLinks {
        &self.sample_data_links[i]
    }
    /// Links of sample_annotation `i`.
    pub fn annotation_links(&self, i: usize) -> &AnnotationLinks {
        &self.annotation_links[i]
    }

    /// `ego_from_sensor` pose of calibrated_sensor `i`.
    pub fn ego_from_sensor(&self, i: usize) -> &Isometry3<f64> {
        &self.ego_from_sensor[i]
    }
    /// `global_from_ego` pose of ego_pose `i`.
    pub fn global_from_ego(&self, i: usize) -> &Isometry3<f64> {
        &self.global_from_ego[i]
    }
    /// Normalised rotation of sample_annotation `i` (global frame).
    pub fn annotation_rotation(&self, i: usize) -> &UnitQuaternion<f64> {
        &self.annotation_rotation[i]
    }

    /// Annotation indices of sample `i`, in file order (the devkit's `sample['anns']`).
    pub fn sample_annotations(&self, i: usize) -> &[usize] {
        &self.sample_annotations[i]
    }
    /// Keyframe sample_data indices of sample `i` (all sensors, file order).
    pub fn sample_keyframes(&self, i: usize) -> &[usize] {
        &self.sample_keyframes[i]
    }
    /// The keyframe sample_data of sample `i` for a channel (the devkit's `sample['data'][ch]`).
    pub fn sample_keyframe(&self, i: usize, channel: &str) -> Option<usize> {
        self.sample_keyframes[i]
            .iter()
            .copied()
            .find(|&sd| self.channel(sd) == channel)
    }

    /// Sensor channel of sample_data `i`, e.g. `RADAR_FRONT`.
    pub fn channel(&self, i: usize) -> &str {
        &self.sensor[self.sample_data_links[i].sensor].channel
    }
    /// Sensor modality of sample_data `i` (`radar`, `lidar`, `camera`).
    pub fn modality(&self, i: usize) -> &str {
        &self.sensor[self.sample_data_links[i].sensor].modality
    }
    /// Absolute path of sample_data `i`'s file.
    pub fn data_path(&self, i: usize) -> PathBuf {
        self.dataroot.join(&self.sample_data[i].filename)
    }
    /// Category name of sample_annotation `i`.
    pub fn annotation_category(&self, i: usize) -> &str {
        &self.category[self.annotation_links[i].category].name
    }

    /// Index of the scene with this name.
    pub fn scene_index(&self, name: &str) -> Result<usize, DatasetError> {
        self.scene_by_name
            .get(name)
            .copied()
            .ok_or_else(|| DatasetError::UnknownScene {
                version: self.version.clone(),
                name: name.to_owned(),
            })
    }
    /// The scene with this name.
    pub fn scene_by_name(&self, name: &str) -> Result<&Scene, DatasetError> {
        self.scene_index(name).map(|i| &self.scene[i])
    }
    /// Scene names in file order.
    pub fn scene_names(&self) -> Vec<&str> {
        self.scene
            .records()
            .iter()
            .map(|s| s.name.as_str())
            .collect()
    }

    /// Sample indices of scene `i` in time order (following `next` from `first_sample_token`).
    pub fn scene_samples(&self, i: usize) -> Result<Vec<usize>, DatasetError> {
        let mut out = Vec::new();
        let mut cur = Some(self.scene_links[i].first_sample);
        while let Some(s) = cur {
            if out.len() > self.sample.len() || self.sample_links[s].scene != i {
                return Err(DatasetError::Inconsistent {
                    table: "scene",
                    token: self.scene[i].token.clone(),
                    message: format!(
                        "sample chain from first_sample_token reaches sample {:?} that loops or belongs to another scene",
                        self.sample[s].token
                    ),
                });
            }
            out.push(s);
            cur = self.sample_links[s].next;
        }
        Ok(out)
    }
}
