//! Reading and validating a robot description file (TOML).
//!
//! The file format mirrors [`crate::Robot`]: `[robot]`, then `[[link]]` entries (each but
//! the base with a `[link.joint]`), `[[muscle]]` entries with a via-point `path`, and a
//! `[racket]` with its `[racket.marker]`. `config/robots/kengoro-right-arm.toml` documents
//! the frames and units. Every problem is reported with the file, the item and what is
//! wrong, so that a typo in a 600-line description is found in seconds.

use crate::robot::{Joint, Link, Marker, Muscle, Racket, Robot, ViaPoint};
use glam::DVec3;
use myoflow_schema::{MAX_JOINTS, MAX_MUSCLES};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

pub use crate::file_error::FileError as DescriptionError;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    robot: RawRobot,
    #[serde(default)]
    link: Vec<RawLink>,
    #[serde(default)]
    muscle: Vec<RawMuscle>,
    racket: RawRacket,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: String,
    #[serde(default = "default_gravity")]
    gravity: [f64; 3],
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    name: String,
    parent: Option<String>,
    mass: f64,
    #[serde(default)]
    com: [f64; 3],
    inertia: [f64; 3],
    joint: Option<RawJoint>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    name: String,
    origin: [f64; 3],
    axis: [f64; 3],
    lower: f64,
    upper: f64,
    #[serde(default)]
    damping: f64,
    #[serde(default)]
    stiffness: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMuscle {
    name: String,
    k: f64,
    t_offset: f64,
    t_max: f64,
    path: Vec<RawViaPoint>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawViaPoint {
    link: String,
    pos: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRacket {
    link: String,
    grip: [f64; 3],
    face_center: [f64; 3],
    face_normal: [f64; 3],
    face_long_axis: [f64; 3],
    face_semi_axes: [f64; 2],
    marker: RawMarker,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMarker {
    dictionary: String,
    id: u32,
    size: f64,
    center: [f64; 3],
    x_axis: [f64; 3],
    normal: [f64; 3],
}

impl Robot {
    /// Reads and validates a description file.
    pub fn load(path: impl AsRef<Path>) -> Result<Robot, DescriptionError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| DescriptionError::Io {
            file: path.to_owned(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates description text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Robot, DescriptionError> {
        let raw: RawFile = toml::from_str(text).map_err(|e| DescriptionError::Parse {
            file: file.to_owned(),
            message: toml_message(text, &e),
        })?;
        Validator { file }.robot(raw)
    }
}

/// `toml`'s message with the line number spelled out, because its own rendering of the
/// location is several lines of ASCII art.
pub(crate) fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim().to_owned();
    match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            format!("line {line}: {msg}")
        }
        None => msg,
    }
}

struct Validator<'a> {
    file: &'a Path,
}

impl Validator<'_> {
    fn err(&self, item: impl Into<String>, problem: impl Into<String>) -> DescriptionError {
        DescriptionError::Invalid {
            file: self.file.to_owned(),
            item: item.into(),
            problem: problem.into(),
        }
    }

    fn finite(&self, item: &str, field: &str, v: &[f64]) -> Result<(), DescriptionError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.err(item, format!("{field} must be finite, got {v:?}")))
        }
    }

    fn vec3(&self, item: &str, field: &str, v: [f64; 3]) -> Result<DVec3, DescriptionError> {
        self.finite(item, field, &v)?;
        Ok(DVec3::from_array(v))
    }

    fn unit(&self, item: &str, field: &str, v: [f64; 3]) -> Result<DVec3, DescriptionError> {
        let v = self.vec3(item, field, v)?;
        if v.length() < 1e-9 {
            return Err(self.err(item, format!("{field} must not be the zero vector")));
        }
        Ok(v.normalize())
    }

    fn positive(&self, item: &str, field: &str, v: f64) -> Result<f64, DescriptionError> {
        self.finite(item, field, &[v])?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(item, format!("{field} must be positive, got {v}")))
        }
    }

    fn non_negative(&self, item: &str, field: &str, v: f64) -> Result<f64, DescriptionError> {
        self.finite(item, field, &[v])?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(item, format!("{field} must not be negative, got {v}")))
        }
    }

    fn robot(&self, raw: RawFile) -> Result<Robot, DescriptionError> {
        let gravity = self.vec3("robot", "gravity", raw.robot.gravity)?;
        let (links, joints) = self.links(&raw.link)?;
        let link_of = |item: &str, name: &str| {
            links
                .iter()
                .position(|l| l.name == name)
                .ok_or_else(|| self.err(item, format!("unknown link '{name}'")))
        };
        let muscles = self.muscles(&raw.muscle, &link_of)?;
        let racket = self.racket(&raw.racket, &link_of)?;
        Ok(Robot {
            name: raw.robot.name,
            gravity,
            links,
            joints,
            muscles,
            racket,
        })
    }

    fn links(&self, raw: &[RawLink]) -> Result<(Vec<Link>, Vec<Joint>), DescriptionError> {
        let mut index: BTreeMap<&str, usize> = BTreeMap::new();
        let mut joint_names: BTreeMap<&str, ()> = BTreeMap::new();
        let mut links: Vec<Link> = Vec::with_capacity(raw.len());
        let mut joints: Vec<Joint> = Vec::new();
        if raw.is_empty() {
            return Err(self.err("link", "the description has no links"));
        }
        for (i, l) in raw.iter().enumerate() {
            let item = format!("link '{}'", l.name);
            if index.insert(&l.name, i).is_some() {
                return Err(self.err(&item, "duplicate link name"));
            }
            let mass = self.positive(&item, "mass", l.mass)?;
            let com = self.vec3(&item, "com", l.com)?;
            self.finite(&item, "inertia", &l.inertia)?;
            if l.inertia.iter().any(|&v| v <= 0.0) {
                return Err(self.err(&item, "inertia must be positive on every axis"));
            }
            let (parent, joint, ancestors) = match (&l.parent, &l.joint, i) {
                (None, None, 0) => (None, None, 0u32),
                (None, _, 0) => {
                    return Err(self.err(&item, "the base link (the first) cannot have a joint"));
                }
                (None, _, _) => {
                    return Err(self.err(
                        &item,
                        "has no parent; only the first link (the base) may have none",
                    ));
                }
                (Some(_), _, 0) => {
                    return Err(self.err(&item, "the first link is the base and has no parent"));
                }
                (Some(_), None, _) => {
                    return Err(self.err(&item, "has a parent but no [link.joint]"));
                }
                (Some(p), Some(j), _) => {
                    let &pi = index.get(p.as_str()).filter(|&&pi| pi < i).ok_or_else(|| {
                        self.err(
                            &item,
                            format!(
                                "unknown parent link '{p}' (parents must come before children)"
                            ),
                        )
                    })?;
                    let ji = joints.len();
                    if ji >= MAX_JOINTS {
                        return Err(self.err(
                            &item,
                            format!("more joints than the wire schema carries (MAX_JOINTS = {MAX_JOINTS})"),
                        ));
                    }
                    let jitem = format!("joint '{}'", j.name);
                    if joint_names.insert(&j.name, ()).is_some() {
                        return Err(self.err(&jitem, "duplicate joint name"));
                    }
                    let origin = self.vec3(&jitem, "origin", j.origin)?;
                    let axis = self.unit(&jitem, "axis", j.axis)?;
                    self.finite(&jitem, "lower/upper", &[j.lower, j.upper])?;
                    if j.lower >= j.upper {
                        return Err(self.err(
                            &jitem,
                            format!("inverted limits: lower {} >= upper {}", j.lower, j.upper),
                        ));
                    }
                    let damping = self.non_negative(&jitem, "damping", j.damping)?;
                    let stiffness = self.non_negative(&jitem, "stiffness", j.stiffness)?;
                    joints.push(Joint {
                        name: j.name.clone(),
                        parent_link: pi,
                        child_link: i,
                        origin,
                        axis,
                        lower: j.lower,
                        upper: j.upper,
                        damping,
                        stiffness,
                    });
                    (Some(pi), Some(ji), links[pi].ancestor_joints | (1u32 << ji))
                }
            };
            links.push(Link {
                name: l.name.clone(),
                parent,
                joint,
                mass,
                com,
                inertia: DVec3::from_array(l.inertia),
                ancestor_joints: ancestors,
            });
        }
        if joints.is_empty() {
            return Err(self.err("link", "the description has no joints"));
        }
        Ok((links, joints))
    }

    fn muscles(
        &self,
        raw: &[RawMuscle],
        link_of: &dyn Fn(&str, &str) -> Result<usize, DescriptionError>,
    ) -> Result<Vec<Muscle>, DescriptionError> {
        if raw.is_empty() {
            return Err(self.err("muscle", "the description has no muscles"));
        }
        if raw.len() > MAX_MUSCLES {
            return Err(self.err(
                "muscle",
                format!(
                    "{} muscles: more than the wire schema carries (MAX_MUSCLES = {MAX_MUSCLES})",
                    raw.len()
                ),
            ));
        }
        let mut names = BTreeMap::new();
        let mut out = Vec::with_capacity(raw.len());
        for m in raw {
            let item = format!("muscle '{}'", m.name);
            if names.insert(m.name.as_str(), ()).is_some() {
                return Err(self.err(&item, "duplicate muscle name"));
            }
            let k = self.positive(&item, "k", m.k)?;
            let t_offset = self.non_negative(&item, "t_offset", m.t_offset)?;
            let t_max = self.positive(&item, "t_max", m.t_max)?;
            if t_offset > t_max {
                return Err(self.err(&item, format!("t_offset {t_offset} exceeds t_max {t_max}")));
            }
            if m.path.len() < 2 {
                return Err(self.err(
                    &item,
                    format!("needs at least two via points, has {}", m.path.len()),
                ));
            }
            let mut path = Vec::with_capacity(m.path.len());
            for (k, p) in m.path.iter().enumerate() {
                let pitem = format!("{item}, via point {}", k + 1);
                let link = link_of(&pitem, &p.link)?;
                let pos = self.vec3(&pitem, "pos", p.pos)?;
                path.push(ViaPoint { link, pos });
            }
            out.push(Muscle {
                name: m.name.clone(),
                k,
                t_offset,
                t_max,
                path,
            });
        }
        Ok(out)
    }

    fn racket(
        &self,
        r: &RawRacket,
        link_of: &dyn Fn(&str, &str) -> Result<usize, DescriptionError>,
    ) -> Result<Racket, DescriptionError> {
        let item = "racket";
        let link = link_of(item, &r.link)?;
        let face_normal = self.unit(item, "face_normal", r.face_normal)?;
        let face_long_axis = self.unit(item, "face_long_axis", r.face_long_axis)?;
        if face_normal.dot(face_long_axis).abs() > 1e-6 {
            return Err(self.err(item, "face_long_axis must be perpendicular to face_normal"));
        }
        self.finite(item, "face_semi_axes", &r.face_semi_axes)?;
        if r.face_semi_axes.iter().any(|&v| v <= 0.0) {
            return Err(self.err(item, "face_semi_axes must be positive"));
        }
        let m = &r.marker;
        let mitem = "racket.marker";
        let x_axis = self.unit(mitem, "x_axis", m.x_axis)?;
        let normal = self.unit(mitem, "normal", m.normal)?;
        if x_axis.dot(normal).abs() > 1e-6 {
            return Err(self.err(mitem, "x_axis must be perpendicular to normal"));
        }
        Ok(Racket {
            link,
            grip: self.vec3(item, "grip", r.grip)?,
            face_center: self.vec3(item, "face_center", r.face_center)?,
            face_normal,
            face_long_axis,
            face_semi_axes: r.face_semi_axes,
            marker: Marker {
                dictionary: m.dictionary.clone(),
                id: m.id,
                size: self.positive(mitem, "size", m.size)?,
                center: self.vec3(mitem, "center", m.center)?,
                x_axis,
                normal,
            },
        })
    }
}
