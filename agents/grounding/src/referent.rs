//! Referent detection: which object a person means, from what they said and where they
//! pointed.
//!
//! 1. The semantic filter ([`Taxonomy`]): the known labels a spoken noun may refer to ("tool"
//!    covers the screwdrivers, the pliers, ...), surviving the recogniser's mishearings.
//! 2. The pointing ray at the time of the deictic word ("that", "this", "there"), found from
//!    the word timings ([`deictic_time`], [`ray_at`]).
//! 3. The candidate nearest the ray. [`Method::Paper`] is the paper's heuristic: the smallest
//!    distance from the object's centre to the ray. [`Method::Raycast`] goes beyond it: a ray
//!    hit against each object's box (grown by the ray's uncertainty at that range) wins; among
//!    the rest, the smallest angle between the ray and the direction to the object, so a far
//!    object is not favoured for being far. Both report a confidence and the runner-up.

use std::collections::BTreeMap;

use deixis_schemas::{PointingRay, Word};
use nalgebra::{Rotation3, Vector3};
use serde::Deserialize;

/// The semantic filter's vocabulary.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Taxonomy {
    /// Words that refer to anything.
    #[serde(default)]
    pub generic: Vec<String>,
    /// Noun -> labels it covers.
    pub nouns: BTreeMap<String, Vec<String>>,
    /// What is said -> the noun meant.
    #[serde(default)]
    pub aliases: BTreeMap<String, String>,
}

const BUILT_IN: &str = include_str!("../taxonomy.toml");

impl Taxonomy {
    /// The taxonomy shipped with deixis (`agents/grounding/taxonomy.toml`).
    pub fn built_in() -> Self {
        Self::parse(BUILT_IN, "taxonomy.toml").unwrap_or_default()
    }

    /// Parses a taxonomy file.
    pub fn parse(text: &str, path: &str) -> Result<Self, String> {
        toml::from_str(text)
            .map_err(|e| format!("{path}: {}", deixis_runtime::toml_error(text, &e)))
    }

    /// The nouns named in `text` (after aliases), in the order spoken.
    pub fn nouns_in(&self, text: &str) -> Vec<String> {
        let words: Vec<String> = text
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(str::to_string)
            .collect();
        let mut out = Vec::new();
        let mut i = 0;
        while i < words.len() {
            let pair = words.get(i + 1).map(|n| format!("{} {n}", words[i]));
            if let Some(noun) = pair.as_ref().and_then(|p| self.aliases.get(p)) {
                out.push(noun.clone());
                i += 2;
                continue;
            }
            let w = &words[i];
            if let Some(noun) = self.aliases.get(w) {
                out.push(noun.clone());
            } else if self.nouns.contains_key(w) {
                out.push(w.clone());
            }
            i += 1;
        }
        out
    }

    /// The labels among `available` that `text` may refer to. No noun (or a generic word):
    /// all of them. A noun that covers none of them falls back to labels sharing a word
    /// with it ("cutters" and `wire_cutters`), then to all.
    pub fn filter(&self, text: &str, available: &[String]) -> Vec<String> {
        let nouns: Vec<String> = self
            .nouns_in(text)
            .into_iter()
            .filter(|n| n != "drawer")
            .collect();
        let Some(noun) = nouns.last() else {
            return available.to_vec();
        };
        let covered = self.nouns.get(noun).cloned().unwrap_or_default();
        let hit: Vec<String> = available
            .iter()
            .filter(|l| covered.contains(l))
            .cloned()
            .collect();
        if !hit.is_empty() {
            return hit;
        }
        let stem = noun.trim_end_matches('s');
        let parts: Vec<String> = available
            .iter()
            .filter(|l| l.split('_').any(|p| p.trim_end_matches('s') == stem))
            .cloned()
            .collect();
        if parts.is_empty() {
            available.to_vec()
        } else {
            parts
        }
    }
}

/// Words that point: the gesture that goes with them is the one that counts.
const DEICTIC: [&str; 8] = [
    "that", "this", "there", "here", "those", "these", "the", "it",
];

/// When the deictic word of an utterance was said (its start), else the utterance's middle.
pub fn deictic_time(words: &[Word]) -> Option<u64> {
    let strong = words
        .iter()
        .find(|w| DEICTIC[..6].contains(&w.text.to_lowercase().as_str()));
    let weak = || {
        words
            .iter()
            .find(|w| DEICTIC.contains(&w.text.to_lowercase().as_str()))
    };
    if let Some(w) = strong.or_else(weak) {
        return Some(w.start_ns);
    }
    let (first, last) = (words.first()?, words.last()?);
    Some(first.start_ns / 2 + last.end_ns / 2)
}

/// The ray that goes with a word said at `t_ns`: among the rays from `before_ns` before it to
/// `after_ns` after it (the pointing stroke's apex often lags the word), the steadiest (the
/// hold, not the reach), then the nearest in time.
pub fn ray_at<'a>(
    rays: impl IntoIterator<Item = &'a PointingRay>,
    t_ns: u64,
    before_ns: u64,
    after_ns: u64,
) -> Option<&'a PointingRay> {
    rays.into_iter()
        .filter(|r| {
            r.frame_stamp_ns + before_ns >= t_ns
                && r.frame_stamp_ns <= t_ns.saturating_add(after_ns)
        })
        .min_by(|a, b| {
            a.angular_std_rad
                .total_cmp(&b.angular_std_rad)
                .then(
                    a.frame_stamp_ns
                        .abs_diff(t_ns)
                        .cmp(&b.frame_stamp_ns.abs_diff(t_ns)),
                )
                .then(a.frame_stamp_ns.cmp(&b.frame_stamp_ns))
        })
}

/// Something that may be meant.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// Id.
    pub id: String,
    /// Label.
    pub label: String,
    /// Centre, base frame, metres.
    pub center: [f64; 3],
    /// Size (length, width, height), metres.
    pub extent: [f64; 3],
    /// Yaw of the length axis.
    pub yaw: f64,
}

/// How to choose among candidates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Method {
    /// The paper's heuristic: nearest centre to the ray.
    Paper,
    /// Ray cast against object boxes, then angular distance.
    Raycast,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "paper" => Ok(Self::Paper),
            "raycast" => Ok(Self::Raycast),
            other => Err(format!(
                "unknown referent method {other:?} (paper or raycast)"
            )),
        }
    }
}

/// The chosen candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// Index into the candidates.
    pub index: usize,
    /// Its score: metres from the ray (paper) or radians off it (raycast; 0 for a hit).
    pub score: f64,
    /// Confidence in [0, 1]: how clearly it beats the runner-up.
    pub confidence: f64,
    /// The runner-up's index and score.
    pub runner_up: Option<(usize, f64)>,
}

/// A ray (origin, unit direction) from a pointing event.
pub fn ray_of(r: &PointingRay) -> (Vector3<f64>, Vector3<f64>) {
    let d = Vector3::from(r.direction_base);
    let d = if d.norm() > 1e-12 {
        d.normalize()
    } else {
        Vector3::x()
    };
    (Vector3::from(r.origin_base_m), d)
}

/// Distance from `p` to the ray (points behind the origin measure to the origin).
pub fn point_ray_distance(p: &Vector3<f64>, origin: &Vector3<f64>, dir: &Vector3<f64>) -> f64 {
    let t = (p - origin).dot(dir).max(0.0);
    (p - (origin + dir * t)).norm()
}

/// Where the ray enters the candidate's box grown by `grow` metres, if it does.
fn ray_box(c: &Candidate, origin: &Vector3<f64>, dir: &Vector3<f64>, grow: f64) -> Option<f64> {
    let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), -c.yaw);
    let o = rot * (origin - Vector3::from(c.center));
    let d = rot * dir;
    let (mut t0, mut t1) = (0.0_f64, f64::INFINITY);
    for k in 0..3 {
        let half = c.extent[k] / 2.0 + grow;
        if d[k].abs() < 1e-12 {
            if o[k].abs() > half {
                return None;
            }
            continue;
        }
        let (a, b) = ((-half - o[k]) / d[k], (half - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
        if t0 > t1 {
            return None;
        }
    }
    Some(t0)
}

/// Chooses the candidate `ray` refers to. `std_rad` is the ray's angular uncertainty.
pub fn choose(candidates: &[Candidate], ray: &PointingRay, method: Method) -> Option<Choice> {
    let (origin, dir) = ray_of(ray);
    let std = ray.angular_std_rad.clamp(0.005, 0.5);
    let mut scored: Vec<(usize, f64, f64)> = candidates
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let centre = Vector3::from(c.center);
            match method {
                Method::Paper => (i, point_ray_distance(&centre, &origin, &dir), 0.0),
                Method::Raycast => {
                    let to = centre - origin;
                    let angle = if to.norm() < 1e-9 {
                        0.0
                    } else {
                        (to.normalize().dot(&dir)).clamp(-1.0, 1.0).acos()
                    };
                    // A hit on the box grown by a tenth of the ray's spread at that range
                    // scores 0; the entry distance orders hits (the nearer surface is seen).
                    let grow = to.norm() * std * 0.1;
                    match ray_box(c, &origin, &dir, grow) {
                        Some(t) => (i, 0.0, t),
                        None => (i, angle, f64::INFINITY),
                    }
                }
            }
        })
        .collect();
    scored.sort_by(|a, b| {
        a.1.total_cmp(&b.1)
            .then(a.2.total_cmp(&b.2))
            .then(a.0.cmp(&b.0))
    });
    let best = *scored.first()?;
    let runner = scored.get(1).copied();
    // Confidence: the gap to the runner-up against the ray's spread (at the object's range,
    // for distances).
    let confidence = runner.map_or(1.0, |r| {
        let range = (Vector3::from(candidates[best.0].center) - origin)
            .norm()
            .max(0.05);
        let spread = match method {
            Method::Paper => std * range,
            Method::Raycast => std,
        };
        let gap = (r.1 - best.1).max(0.0) / spread;
        (1.0 - (-gap).exp()).clamp(0.0, 1.0)
    });
    Some(Choice {
        index: best.0,
        score: best.1,
        confidence,
        runner_up: runner.map(|r| (r.0, r.1)),
    })
}

/// Where on the table (height `table_z`) the ray lands, if it goes down.
pub fn location(ray: &PointingRay, table_z: f64) -> Option<[f64; 3]> {
    let (o, d) = ray_of(ray);
    if d.z > -1e-6 {
        return None;
    }
    let t = (table_z - o.z) / d.z;
    Some((o + d * t).into())
}

/// The horizontal direction the ray points in (unit, z = 0).
pub fn direction(ray: &PointingRay) -> Option<[f64; 3]> {
    let (_, d) = ray_of(ray);
    let h = Vector3::new(d.x, d.y, 0.0);
    (h.norm() > 1e-6).then(|| h.normalize().into())
}
