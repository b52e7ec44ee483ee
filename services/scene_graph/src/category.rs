//! Room categories from the objects in a room: a naive-Bayes posterior over the HM3D room types
//! with the object–room vote table the simulator's worlds are populated from
//! (`configs/semantics/hm3d_object_room.tsv`, [`Stats::builtin`]).
//!
//! P(room | o₁…oₙ) ∝ P(room) · Πᵢ P(oᵢ | room), with P(o | room) the category's share of the
//! room type's votes (Laplace-smoothed) and P(room) the room type's share of all votes.
//! Categories the table does not know carry no evidence.

#[cfg(doc)]
use seeker_sim::world::segment::RoomShape;
use seeker_sim::world::stats::{HALLWAY, ROOM_TYPES, Stats};

/// Label of a room without evidence.
pub const UNKNOWN_ROOM: &str = "unknown";

/// How sure a corridor shape makes the hallway label: a long lab or a galley kitchen can be as
/// narrow.
const CORRIDOR_HALLWAY_CONFIDENCE: f32 = 0.9;

/// Classifies rooms by their objects.
#[derive(Debug, Clone)]
pub struct RoomClassifier {
    stats: Stats,
    /// Votes per room type over all categories.
    totals: [f64; 10],
    /// Laplace smoothing count.
    alpha: f64,
    vocabulary: f64,
}

impl RoomClassifier {
    /// A classifier over `stats`.
    pub fn new(stats: Stats) -> Self {
        let mut totals = [0.0; 10];
        for c in &stats.categories {
            for (t, v) in totals.iter_mut().zip(c.votes) {
                *t += v as f64;
            }
        }
        let vocabulary = stats.categories.len().max(1) as f64;
        Self {
            stats,
            totals,
            alpha: 1.0,
            vocabulary,
        }
    }

    /// Whether `category` is an object category of the table.
    pub fn knows(&self, category: &str) -> bool {
        self.stats.get(category).is_some()
    }

    /// [`Self::classify`] for a room whose shape is known: a corridor-shaped room
    /// ([`RoomShape::is_corridor`]) is a hallway whatever its objects. A corridor carries few
    /// objects of its own, and the ones seen along it include those of the rooms seen through
    /// its doors: their votes would call every floor's corridor its living room.
    pub fn classify_room<'a>(
        &self,
        objects: impl IntoIterator<Item = &'a str>,
        corridor: bool,
    ) -> (&'static str, f32) {
        if corridor {
            return (ROOM_TYPES[HALLWAY], CORRIDOR_HALLWAY_CONFIDENCE);
        }
        self.classify(objects)
    }

    /// The most probable room type by its objects and its posterior probability;
    /// [`UNKNOWN_ROOM`] and 0 without known objects.
    pub fn classify<'a>(&self, objects: impl IntoIterator<Item = &'a str>) -> (&'static str, f32) {
        let grand: f64 = self.totals.iter().sum();
        if grand <= 0.0 {
            return (UNKNOWN_ROOM, 0.0);
        }
        let mut log_post: [f64; 10] = self.totals.map(|t| (t.max(1.0) / grand).ln());
        let mut evidence = 0;
        for o in objects {
            let Some(row) = self.stats.get(o) else {
                continue;
            };
            evidence += 1;
            for (r, lp) in log_post.iter_mut().enumerate() {
                let p = (row.votes[r] as f64 + self.alpha)
                    / (self.totals[r] + self.alpha * self.vocabulary);
                *lp += p.ln();
            }
        }
        if evidence == 0 {
            return (UNKNOWN_ROOM, 0.0);
        }
        let max = log_post.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = log_post.iter().map(|l| (l - max).exp()).sum();
        let (best, lp) = log_post
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, l)| (i, *l))
            .unwrap_or((0, max));
        (ROOM_TYPES[best], ((lp - max).exp() / z) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typical_objects_give_their_room_type() {
        let c = RoomClassifier::new(Stats::builtin());
        assert_eq!(c.classify(["toilet", "sink"]).0, "bathroom");
        assert_eq!(c.classify(["bed", "nightstand"]).0, "bedroom");
        assert_eq!(c.classify(["refrigerator", "stove"]).0, "kitchen");
        let (label, p) = c.classify(["toilet", "sink", "towel"]);
        assert_eq!(label, "bathroom");
        assert!(p > 0.9 && p <= 1.0, "{p}");
    }

    #[test]
    fn a_corridor_is_a_hallway_whatever_its_objects() {
        let c = RoomClassifier::new(Stats::builtin());
        let seen = ["sofa", "tv", "coffee table"];
        assert_eq!(c.classify(seen).0, "living room");
        assert_eq!(c.classify_room(seen, true), ("hallway", 0.9));
        assert_eq!(c.classify_room([], true), ("hallway", 0.9));
        // A room of another shape goes by its objects, and is unknown without them.
        assert_eq!(c.classify_room(seen, false), c.classify(seen));
        assert_eq!(c.classify_room([], false), (UNKNOWN_ROOM, 0.0));
    }

    #[test]
    fn a_room_without_known_objects_is_unknown() {
        let c = RoomClassifier::new(Stats::builtin());
        assert_eq!(c.classify([]), (UNKNOWN_ROOM, 0.0));
        assert_eq!(c.classify(["no such thing"]), (UNKNOWN_ROOM, 0.0));
        assert!(!c.knows("no such thing") && c.knows("chair"));
    }
}
