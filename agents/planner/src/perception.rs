//! The perception API on the grounding agents' streams: what a program learns of the world.
//!
//! The planner agent keeps the latest scene objects and hand state and the recent pointing
//! rays and gestures; [`Perception`] answers the API's calls for one instruction (its words
//! and their timings), with referent detection from `deixis-grounding`.

use std::collections::VecDeque;

use deixis_grounding::referent::{self, Candidate, Method, Taxonomy};
use deixis_grounding::scene::UNKNOWN_LABEL;
use deixis_panda::world::{Drawer, DRAWER_GRID, DRAWER_SIZE};
use deixis_schemas::{Gesture, HandState, PointingRay, SceneObjects, SpeechWords};

use crate::lang::Value;

/// How long rays and gestures are kept, ns.
const KEEP_NS: u64 = 20_000_000_000;
/// Rays considered for a deictic word: from this long before it...
const RAY_BEFORE_NS: u64 = 500_000_000;
/// ... to this long after it.
const RAY_AFTER_NS: u64 = 2_000_000_000;

/// What the planner knows of the world from the grounding streams.
#[derive(Clone, Debug)]
pub struct World {
    /// The latest scene objects.
    pub objects: Option<SceneObjects>,
    /// The latest hand state.
    pub hands: Option<HandState>,
    /// Recent pointing rays.
    pub rays: VecDeque<PointingRay>,
    /// Recent gestures (each gesture's latest report).
    pub gestures: VecDeque<Gesture>,
    /// Whether the scene has the drawer cabinet.
    pub cabinet: bool,
    /// The semantic filter.
    pub taxonomy: Taxonomy,
    /// Referent detection method.
    pub method: Method,
    /// The path the robot drew last (its `draw_path` command's points).
    pub drawn: Vec<[f64; 3]>,
}

impl World {
    /// Nothing seen yet.
    pub fn new(cabinet: bool, method: Method) -> Self {
        Self {
            objects: None,
            hands: None,
            rays: VecDeque::new(),
            gestures: VecDeque::new(),
            cabinet,
            taxonomy: Taxonomy::built_in(),
            method,
            drawn: Vec::new(),
        }
    }

    /// Keeps a ray.
    pub fn ray(&mut self, r: PointingRay) {
        let now = r.frame_stamp_ns;
        self.rays.push_back(r);
        while self
            .rays
            .front()
            .is_some_and(|f| f.frame_stamp_ns + KEEP_NS < now)
        {
            self.rays.pop_front();
        }
    }

    /// Keeps a gesture (a later report of the same gesture replaces the earlier).
    pub fn gesture(&mut self, g: Gesture) {
        let end = g.end_ns;
        self.gestures
            .retain(|x| !(x.start_ns == g.start_ns && x.handedness == g.handedness));
        self.gestures.push_back(g);
        while self
            .gestures
            .front()
            .is_some_and(|f| f.end_ns + KEEP_NS < end)
        {
            self.gestures.pop_front();
        }
    }

    /// The gesture made with an utterance: the longest overlapping its words (give or take
    /// a second), if any.
    pub fn gesture_for(&self, words: &SpeechWords) -> Option<&Gesture> {
        let start = words.words.first()?.start_ns.saturating_sub(1_000_000_000);
        let end = words.words.last()?.end_ns + 1_500_000_000;
        self.gestures
            .iter()
            .filter(|g| {
                g.start_ns <= end && g.end_ns >= start && g.label != "none" && g.label != "unknown"
            })
            .max_by_key(|g| (g.end_ns - g.start_ns, g.start_ns))
    }

    /// Labels of the objects in view.
    pub fn labels(&self) -> Vec<String> {
        let mut l: Vec<String> = self
            .objects
            .iter()
            .flat_map(|o| o.objects.iter().map(|x| x.label.clone()))
            .collect();
        l.sort();
        l.dedup();
        l
    }
}

/// The perception API for one instruction.
pub struct Perception<'a> {
    /// The world as grounded.
    pub world: &'a World,
    /// The instruction.
    pub words: &'a SpeechWords,
}

/// Perception functions: name, fewest and most arguments.
pub const API: [(&str, usize, usize); 11] = [
    ("detect_referred_obj_pos", 1, 1),
    ("detect_referred_objs_pos", 1, 1),
    ("detect_referred_pos", 0, 0),
    ("detect_referred_direction", 0, 0),
    ("detect_hand_center_pos", 0, 0),
    ("detect_obj_pos", 1, 1),
    ("get_obj_names", 0, 0),
    ("get_gesture_size", 0, 0),
    ("get_drawer_pos", 2, 2),
    ("detect_traced_path", 0, 0),
    ("get_drawn_path", 0, 0),
];

fn name_arg(args: &[Value]) -> Result<String, String> {
    match args.first() {
        Some(Value::Str(s)) => Ok(s.clone()),
        Some(other) => Err(format!("needs an object name, not a {}", other.type_name())),
        None => Err("needs an object name".into()),
    }
}

fn is_drawer(name: &str) -> bool {
    let n = name.to_lowercase();
    n.contains("drawer") || n.contains("door")
}

impl Perception<'_> {
    /// Candidates a name may refer to: drawers (their handles) or scene objects through the
    /// semantic filter. Clusters the scene agent could not name (`unknown`: a rack seen in
    /// pieces, the person's own hand over the table) are candidates only when nothing in view
    /// is named: "that one" means one of the things the robot recognises, and the hand that
    /// points lies on its own ray.
    fn candidates(&self, name: &str) -> Vec<Candidate> {
        if is_drawer(name) && self.world.cabinet {
            let mut out = Vec::new();
            for row in 0..DRAWER_GRID {
                for col in 0..DRAWER_GRID {
                    let d = Drawer {
                        row,
                        col,
                        opening: 0.0,
                    };
                    out.push(Candidate {
                        id: format!("drawer-{}-{}", row + 1, col + 1),
                        label: "drawer".into(),
                        center: d.handle().into(),
                        extent: [0.02, DRAWER_SIZE * 0.9, DRAWER_SIZE * 0.9],
                        yaw: 0.0,
                    });
                }
            }
            return out;
        }
        let Some(objects) = &self.world.objects else {
            return Vec::new();
        };
        let labels = self.world.labels();
        let named: Vec<String> = labels
            .iter()
            .filter(|l| *l != UNKNOWN_LABEL)
            .cloned()
            .collect();
        let allowed = self
            .world
            .taxonomy
            .filter(name, if named.is_empty() { &labels } else { &named });
        objects
            .objects
            .iter()
            .filter(|o| allowed.contains(&o.label))
            .map(|o| Candidate {
                id: o.id.clone(),
                label: o.label.clone(),
                center: o.center_base_m,
                extent: o.extent_m,
                yaw: o.yaw_rad,
            })
            .collect()
    }

    fn ray(&self) -> Result<&PointingRay, String> {
        let t = referent::deictic_time(&self.words.words).ok_or("the instruction has no words")?;
        referent::ray_at(&self.world.rays, t, RAY_BEFORE_NS, RAY_AFTER_NS)
            .ok_or_else(|| "I did not see where you pointed".to_string())
    }

    /// Whether the pointing a `detect_referred_*` call (`name`) needs was seen: a ray around
    /// the instruction's deictic word, or for the plural any ray during the instruction.
    pub fn pointing_seen(&self, name: &str) -> bool {
        if name != "detect_referred_objs_pos" {
            return self.ray().is_ok();
        }
        let (start, end) = (
            self.words.words.first().map_or(0, |w| w.start_ns),
            self.words.words.last().map_or(0, |w| w.end_ns) + RAY_AFTER_NS,
        );
        self.world
            .rays
            .iter()
            .any(|r| r.frame_stamp_ns + RAY_BEFORE_NS >= start && r.frame_stamp_ns <= end)
    }

    /// Whether the instruction refers by gesture ("that", "there") and no pointing was seen
    /// around it (no ray, or the hand seen with the words was not called pointing): why a
    /// planner has no program for it, whatever the planner says.
    pub fn pointing_missing(&self) -> bool {
        let deictic = self.words.words.iter().any(|w| {
            crate::rules::DEICTIC.contains(
                &w.text
                    .to_lowercase()
                    .trim_matches(|c: char| !c.is_alphanumeric()),
            )
        });
        let pointed = self
            .world
            .gesture_for(self.words)
            .is_some_and(|g| g.label == "pointing");
        deictic && (self.ray().is_err() || !pointed)
    }

    /// The referent chosen for `name`: (candidate, how sure).
    pub fn referent(&self, name: &str) -> Result<(Candidate, f64), String> {
        let candidates = self.candidates(name);
        if candidates.is_empty() {
            return Err(format!("I see no {name}"));
        }
        let ray = self.ray()?;
        let choice = referent::choose(&candidates, ray, self.world.method)
            .ok_or_else(|| format!("I see no {name}"))?;
        Ok((candidates[choice.index].clone(), choice.confidence))
    }

    /// Calls a perception function; `None` if `name` is not one.
    pub fn call(&self, name: &str, args: &[Value]) -> Option<Result<Value, String>> {
        let result = match name {
            "detect_referred_obj_pos" => name_arg(args)
                .and_then(|n| self.referent(&n))
                .map(|(c, _)| Value::Vec3(c.center)),
            "detect_referred_objs_pos" => name_arg(args).and_then(|n| {
                let candidates = self.candidates(&n);
                let (start, end) = (
                    self.words.words.first().map_or(0, |w| w.start_ns),
                    self.words.words.last().map_or(0, |w| w.end_ns) + RAY_AFTER_NS,
                );
                let mut chosen: Vec<usize> = Vec::new();
                for r in self.world.rays.iter().filter(|r| {
                    r.frame_stamp_ns + RAY_BEFORE_NS >= start && r.frame_stamp_ns <= end
                }) {
                    if let Some(c) = referent::choose(&candidates, r, self.world.method) {
                        if !chosen.contains(&c.index) {
                            chosen.push(c.index);
                        }
                    }
                }
                if chosen.is_empty() {
                    return Err("I did not see where you pointed".into());
                }
                Ok(Value::List(
                    chosen
                        .iter()
                        .map(|&i| Value::Vec3(candidates[i].center))
                        .collect(),
                ))
            }),
            "detect_referred_pos" => self.ray().and_then(|r| {
                referent::location(r, 0.0)
                    .map(Value::Vec3)
                    .ok_or_else(|| "you pointed above the table".into())
            }),
            "detect_referred_direction" => self.ray().and_then(|r| {
                referent::direction(r)
                    .map(Value::Vec3)
                    .ok_or_else(|| "you pointed straight down".into())
            }),
            "detect_traced_path" => {
                // The pointing fingertip's positions around the instruction, in order: the
                // shape the finger drew in the air.
                let (start, end) = (
                    self.words.words.first().map_or(0, |w| w.start_ns),
                    self.words.words.last().map_or(0, |w| w.end_ns) + RAY_AFTER_NS,
                );
                let path: Vec<Value> = self
                    .world
                    .rays
                    .iter()
                    .filter(|r| {
                        r.frame_stamp_ns + RAY_BEFORE_NS >= start && r.frame_stamp_ns <= end
                    })
                    .map(|r| Value::Vec3(r.origin_base_m))
                    .collect();
                if path.len() < 2 {
                    Err("I did not see your finger trace a shape".into())
                } else {
                    Ok(Value::List(path))
                }
            }
            "get_drawn_path" => {
                if self.world.drawn.is_empty() {
                    Err("I have not drawn anything".into())
                } else {
                    Ok(Value::List(
                        self.world.drawn.iter().copied().map(Value::Vec3).collect(),
                    ))
                }
            }
            "detect_hand_center_pos" => self
                .world
                .hands
                .as_ref()
                .and_then(|h| h.hands.first())
                .map(|h| {
                    let l = &h.landmarks_base_m;
                    let mut c = [0.0; 3];
                    for i in [0, 5, 9, 13, 17] {
                        for k in 0..3 {
                            c[k] += l[i][k] / 5.0;
                        }
                    }
                    Value::Vec3(c)
                })
                .ok_or_else(|| "I do not see your hand".into()),
            "detect_obj_pos" => name_arg(args).and_then(|n| {
                let c = self.candidates(&n);
                let colours: Vec<Option<[u8; 3]>> = c
                    .iter()
                    .map(|x| {
                        self.world.objects.as_ref().and_then(|o| {
                            o.objects
                                .iter()
                                .find(|y| y.id == x.id)
                                .and_then(|y| y.color_rgb)
                        })
                    })
                    .collect();
                // The best description match; ties go to the first by id (an ambiguous
                // description is a guess, as it would be for a person).
                let best = c
                    .iter()
                    .zip(&colours)
                    .enumerate()
                    .max_by_key(|(i, (x, rgb))| {
                        (describe_score(&n, &x.label, **rgb), std::cmp::Reverse(*i))
                    })
                    .map(|(i, _)| i);
                best.map(|i| Value::Vec3(c[i].center))
                    .ok_or_else(|| format!("I see no {n}"))
            }),
            "get_obj_names" => Ok(Value::List(
                self.world.labels().into_iter().map(Value::Str).collect(),
            )),
            "get_gesture_size" => self
                .world
                .gesture_for(self.words)
                .and_then(|g| g.size_m)
                .map(Value::Float)
                .ok_or_else(|| "I did not see a gesture showing a size".into()),
            "get_drawer_pos" => {
                let (Some(r), Some(c)) = (
                    args.first().and_then(Value::as_f64),
                    args.get(1).and_then(Value::as_f64),
                ) else {
                    return Some(Err("row and column must be numbers".into()));
                };
                if !(1.0..=8.0).contains(&r)
                    || !(1.0..=8.0).contains(&c)
                    || r.fract() != 0.0
                    || c.fract() != 0.0
                {
                    return Some(Err(format!(
                        "there is no drawer at row {r}, column {c} (1 to 8)"
                    )));
                }
                let d = Drawer {
                    row: r as usize - 1,
                    col: c as usize - 1,
                    opening: 0.0,
                };
                Ok(Value::Vec3(d.handle().into()))
            }
            _ => return None,
        };
        Some(result)
    }
}

/// Colour words and the colour they name.
const COLOURS: [(&str, [u8; 3]); 8] = [
    ("red", [200, 40, 40]),
    ("blue", [40, 100, 200]),
    ("green", [40, 160, 60]),
    ("yellow", [220, 200, 40]),
    ("orange", [230, 130, 30]),
    ("black", [40, 40, 40]),
    ("grey", [128, 128, 128]),
    ("white", [230, 230, 230]),
];

/// How well a description fits an object: words sharing a stem with the label's parts
/// ("hexagonal" and `hex_screwdriver`), and colour words near its colour.
pub fn describe_score(description: &str, label: &str, rgb: Option<[u8; 3]>) -> u32 {
    let parts: Vec<&str> = label.split('_').collect();
    let mut score = 0;
    for w in description
        .to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| w.len() >= 3)
    {
        if parts
            .iter()
            .any(|p| p.len() >= 3 && (w.starts_with(p) || p.starts_with(w)))
        {
            score += 2;
        }
        if let (Some((_, c)), Some(rgb)) = (COLOURS.iter().find(|(n, _)| *n == w), rgb) {
            let d: i32 = (0..3)
                .map(|k| (i32::from(c[k]) - i32::from(rgb[k])).abs())
                .sum();
            if d < 200 {
                score += 1;
            }
        }
    }
    score
}

#[cfg(test)]
mod tests {
    use super::*;
    use deixis_schemas::{Envelope, Handedness, SceneObject, Word};

    fn object(id: &str, label: &str, center: [f64; 3]) -> SceneObject {
        SceneObject {
            id: id.into(),
            label: label.into(),
            center_base_m: center,
            extent_m: [0.05, 0.05, 0.09],
            yaw_rad: 0.0,
            color_rgb: None,
            confidence: if label == UNKNOWN_LABEL { 0.1 } else { 0.9 },
        }
    }

    /// The fingertip of the pointing hand, and its ray: toward (0.5, 0.23, 0.045), 3 cm
    /// beside the cup at (0.5, 0.2).
    const TIP: [f64; 3] = [0.95, 0.2, 0.3];

    fn ray_direction() -> [f64; 3] {
        let to = [0.5 - TIP[0], 0.23 - TIP[1], 0.045 - TIP[2]];
        let n = (to[0] * to[0] + to[1] * to[1] + to[2] * to[2]).sqrt();
        [to[0] / n, to[1] / n, to[2] / n]
    }

    /// A world holding `objects` and one ray along [`ray_direction`], 1 s into the session.
    fn world_with(objects: Vec<SceneObject>) -> World {
        let mut world = World::new(false, Method::Paper);
        world.objects = Some(SceneObjects {
            envelope: Envelope::default(),
            frame_stamp_ns: 0,
            objects,
        });
        world.ray(PointingRay {
            envelope: Envelope::default(),
            handedness: Handedness::Right,
            frame_stamp_ns: 1_000_000_000,
            origin_base_m: TIP,
            direction_base: ray_direction(),
            angular_std_rad: 0.05,
        });
        world
    }

    /// "give me that one", its words 0.2 s apart from 0.8 s.
    fn that_one() -> SpeechWords {
        SpeechWords {
            envelope: Envelope::default(),
            utterance: 0,
            words: ["give", "me", "that", "one"]
                .iter()
                .enumerate()
                .map(|(i, w)| Word {
                    text: (*w).into(),
                    start_ns: 800_000_000 + 200_000_000 * i as u64,
                    end_ns: 950_000_000 + 200_000_000 * i as u64,
                    confidence: 1.0,
                })
                .collect(),
            text: "give me that one".into(),
            is_final: true,
        }
    }

    /// "give me that one", pointed along [`ray_direction`] in a world holding `objects`.
    fn referent_of(objects: Vec<SceneObject>) -> Result<String, String> {
        let world = world_with(objects);
        let words = that_one();
        let p = Perception {
            world: &world,
            words: &words,
        };
        p.referent("one").map(|(c, _)| c.id)
    }

    /// A deictic instruction whose hand the hand agent called something else than pointing,
    /// though it sent a ray, is pointing not detected; called pointing, it is not.
    #[test]
    fn a_hand_not_called_pointing_is_pointing_missing() {
        let words = that_one();
        for (label, missing) in [("fist", true), ("pointing", false)] {
            let mut world = world_with(Vec::new());
            world.gesture(Gesture {
                envelope: Envelope::default(),
                handedness: Handedness::Right,
                label: label.into(),
                confidence: 0.9,
                start_ns: 900_000_000,
                end_ns: 1_300_000_000,
                size_m: None,
            });
            let p = Perception {
                world: &world,
                words: &words,
            };
            assert_eq!(p.pointing_missing(), missing, "{label}");
        }
    }

    #[test]
    fn that_one_is_a_named_object_not_the_pointing_hand() {
        // The person's hand over the table, seen as a cluster 4 cm along the ray, lies
        // nearer the ray than any cup: it is not "that one" while cups are in view.
        let d = ray_direction();
        let hand = [
            TIP[0] + 0.04 * d[0],
            TIP[1] + 0.04 * d[1],
            TIP[2] + 0.04 * d[2],
        ];
        let objects = vec![
            object("obj-1", "cup", [0.5, 0.0, 0.045]),
            object("obj-2", "cup", [0.5, 0.2, 0.045]),
            object("cluster-6", UNKNOWN_LABEL, hand),
        ];
        assert_eq!(referent_of(objects).as_deref(), Ok("obj-2"));
        // With nothing named in view, what the robot cannot name is still offered.
        let objects = vec![
            object("cluster-1", UNKNOWN_LABEL, [0.5, 0.2, 0.045]),
            object("cluster-2", UNKNOWN_LABEL, [0.5, -0.2, 0.045]),
        ];
        assert_eq!(referent_of(objects).as_deref(), Ok("cluster-1"));
    }
}
