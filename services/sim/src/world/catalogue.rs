//! The object kinds a world can contain: plausible sizes, colours, materials, and how they are
//! placed (on the floor, against a wall, on a surface, mounted on a wall). Names match the HM3D
//! statistics table so placement can follow (or defy) it.

/// How an object is placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// Free-standing on the floor.
    Floor,
    /// On the floor with its back against a wall.
    AgainstWall,
    /// On top of another object with a surface (a cup on a table).
    OnSurface,
    /// Hung on a wall, bottom at the given height (cm).
    WallMounted(u16),
}

/// One object kind.
#[derive(Debug, Clone, Copy)]
pub struct Kind {
    pub name: &'static str,
    /// Length (along its facing direction's normal: side to side), depth, height in metres.
    pub size_m: [f64; 3],
    pub placement: Placement,
    /// Its top is a surface other objects can stand on.
    pub surface: bool,
    pub colours: &'static [&'static str],
    pub materials: &'static [&'static str],
    /// At most this many per room.
    pub max_per_room: u8,
}

const WOODS: &[&str] = &["brown", "beige", "white", "black"];
const FABRICS: &[&str] = &["red", "blue", "grey", "green", "beige", "black", "yellow"];
const APPLIANCE: &[&str] = &["white", "grey", "black"];
const SMALL: &[&str] = &["red", "blue", "white", "green", "yellow", "black", "orange"];

macro_rules! kind {
    ($name:expr, [$l:expr, $w:expr, $h:expr], $place:expr, $surface:expr, $colours:expr, $materials:expr, $max:expr) => {
        Kind {
            name: $name,
            size_m: [$l, $w, $h],
            placement: $place,
            surface: $surface,
            colours: $colours,
            materials: $materials,
            max_per_room: $max,
        }
    };
}

use Placement::*;

/// Every kind, sorted by name.
pub const KINDS: &[Kind] = &[
    kind!(
        "armchair",
        [0.85, 0.85, 0.9],
        Floor,
        true,
        FABRICS,
        &["fabric", "leather"],
        3
    ),
    kind!(
        "basket",
        [0.4, 0.3, 0.3],
        Floor,
        false,
        &["brown", "beige", "white"],
        &["wicker", "plastic"],
        2
    ),
    kind!(
        "bathtub",
        [1.7, 0.75, 0.55],
        AgainstWall,
        false,
        &["white"],
        &["ceramic", "acrylic"],
        1
    ),
    kind!(
        "bed",
        [1.6, 2.0, 0.55],
        AgainstWall,
        true,
        &["white", "grey", "blue", "beige"],
        &["fabric", "wood"],
        2
    ),
    kind!(
        "bench",
        [1.2, 0.4, 0.45],
        Floor,
        true,
        WOODS,
        &["wood", "metal"],
        2
    ),
    kind!(
        "bicycle",
        [1.7, 0.5, 1.0],
        AgainstWall,
        false,
        &["red", "blue", "black", "green"],
        &["metal"],
        2
    ),
    kind!(
        "book",
        [0.22, 0.16, 0.04],
        OnSurface,
        false,
        SMALL,
        &["paper"],
        4
    ),
    kind!(
        "bookshelf",
        [0.9, 0.35, 1.8],
        AgainstWall,
        false,
        WOODS,
        &["wood"],
        2
    ),
    kind!(
        "bottle",
        [0.08, 0.08, 0.28],
        OnSurface,
        false,
        &["green", "clear", "blue", "brown"],
        &["glass", "plastic"],
        3
    ),
    kind!(
        "box",
        [0.5, 0.4, 0.35],
        Floor,
        true,
        &["brown", "white"],
        &["cardboard"],
        3
    ),
    kind!(
        "cabinet",
        [0.9, 0.45, 0.9],
        AgainstWall,
        true,
        WOODS,
        &["wood", "metal"],
        3
    ),
    kind!(
        "chair",
        [0.5, 0.5, 0.9],
        Floor,
        false,
        &["red", "blue", "black", "brown", "white", "green"],
        &["wood", "plastic", "metal", "fabric"],
        6
    ),
    kind!(
        "chest of drawers",
        [0.9, 0.5, 1.0],
        AgainstWall,
        true,
        WOODS,
        &["wood"],
        1
    ),
    kind!(
        "clock",
        [0.35, 0.05, 0.35],
        WallMounted(170),
        false,
        &["white", "black", "brown"],
        &["metal", "wood"],
        1
    ),
    kind!(
        "coffee table",
        [1.1, 0.6, 0.45],
        Floor,
        true,
        WOODS,
        &["wood", "glass"],
        1
    ),
    kind!(
        "couch",
        [2.0, 0.9, 0.85],
        AgainstWall,
        true,
        FABRICS,
        &["fabric", "leather"],
        1
    ),
    kind!(
        "cup",
        [0.09, 0.09, 0.1],
        OnSurface,
        false,
        SMALL,
        &["ceramic", "glass", "plastic"],
        4
    ),
    kind!(
        "cushion",
        [0.45, 0.45, 0.15],
        OnSurface,
        false,
        FABRICS,
        &["fabric"],
        4
    ),
    kind!(
        "desk",
        [1.4, 0.7, 0.75],
        AgainstWall,
        true,
        WOODS,
        &["wood", "metal"],
        4
    ),
    kind!(
        "dining table",
        [1.6, 0.9, 0.75],
        Floor,
        true,
        WOODS,
        &["wood", "glass"],
        1
    ),
    kind!(
        "dishwasher",
        [0.6, 0.6, 0.85],
        AgainstWall,
        true,
        APPLIANCE,
        &["metal"],
        1
    ),
    kind!(
        "dresser",
        [1.2, 0.5, 0.85],
        AgainstWall,
        true,
        WOODS,
        &["wood"],
        1
    ),
    kind!(
        "fireplace",
        [1.5, 0.5, 1.1],
        AgainstWall,
        true,
        &["white", "brown", "grey", "black"],
        &["stone", "brick"],
        1
    ),
    kind!(
        "kitchen cabinet",
        [1.2, 0.6, 0.9],
        AgainstWall,
        true,
        &["white", "brown", "grey"],
        &["wood"],
        2
    ),
    kind!(
        "kitchen counter",
        [1.8, 0.6, 0.9],
        AgainstWall,
        true,
        &["white", "grey", "black", "beige"],
        &["stone", "wood"],
        2
    ),
    kind!(
        "lamp",
        [0.35, 0.35, 0.55],
        OnSurface,
        false,
        &["white", "black", "yellow", "beige"],
        &["metal", "ceramic", "fabric"],
        2
    ),
    kind!(
        "laptop",
        [0.34, 0.24, 0.03],
        OnSurface,
        false,
        &["grey", "black", "white"],
        &["metal", "plastic"],
        2
    ),
    kind!(
        "microwave",
        [0.5, 0.38, 0.3],
        OnSurface,
        false,
        APPLIANCE,
        &["metal"],
        1
    ),
    kind!(
        "mirror",
        [0.6, 0.04, 0.9],
        WallMounted(100),
        false,
        &["silver"],
        &["glass"],
        1
    ),
    kind!(
        "monitor",
        [0.6, 0.2, 0.45],
        OnSurface,
        false,
        &["black", "grey", "white"],
        &["plastic"],
        3
    ),
    kind!(
        "nightstand",
        [0.5, 0.4, 0.55],
        AgainstWall,
        true,
        WOODS,
        &["wood"],
        2
    ),
    kind!(
        "oven",
        [0.6, 0.6, 0.9],
        AgainstWall,
        true,
        APPLIANCE,
        &["metal"],
        1
    ),
    kind!(
        "piano",
        [1.5, 0.6, 1.2],
        AgainstWall,
        true,
        &["black", "brown", "white"],
        &["wood"],
        1
    ),
    kind!(
        "picture",
        [0.7, 0.04, 0.5],
        WallMounted(140),
        false,
        &["blue", "red", "green", "yellow", "orange", "white"],
        &["paper", "canvas"],
        3
    ),
    kind!(
        "pillow",
        [0.5, 0.35, 0.15],
        OnSurface,
        false,
        FABRICS,
        &["fabric"],
        4
    ),
    kind!(
        "plant",
        [0.45, 0.45, 0.9],
        Floor,
        false,
        &["green"],
        &["plant"],
        3
    ),
    kind!(
        "plate",
        [0.26, 0.26, 0.03],
        OnSurface,
        false,
        &["white", "blue", "black"],
        &["ceramic"],
        4
    ),
    kind!(
        "printer",
        [0.45, 0.4, 0.3],
        OnSurface,
        false,
        &["white", "black", "grey"],
        &["plastic"],
        1
    ),
    kind!(
        "refrigerator",
        [0.75, 0.7, 1.8],
        AgainstWall,
        false,
        APPLIANCE,
        &["metal"],
        1
    ),
    kind!(
        "shelf",
        [1.0, 0.35, 1.6],
        AgainstWall,
        true,
        WOODS,
        &["wood", "metal"],
        2
    ),
    kind!(
        "shower",
        [0.9, 0.9, 2.0],
        AgainstWall,
        false,
        &["white", "clear"],
        &["glass", "ceramic"],
        1
    ),
    kind!(
        "sink",
        [0.6, 0.45, 0.85],
        AgainstWall,
        false,
        &["white", "grey"],
        &["ceramic", "metal"],
        2
    ),
    kind!(
        "sofa",
        [2.0, 0.9, 0.85],
        AgainstWall,
        true,
        FABRICS,
        &["fabric", "leather"],
        1
    ),
    kind!(
        "stool",
        [0.4, 0.4, 0.65],
        Floor,
        false,
        &["black", "brown", "white", "red"],
        &["wood", "metal"],
        4
    ),
    kind!(
        "stove",
        [0.6, 0.6, 0.9],
        AgainstWall,
        true,
        APPLIANCE,
        &["metal"],
        1
    ),
    kind!(
        "table",
        [1.2, 0.8, 0.75],
        Floor,
        true,
        WOODS,
        &["wood", "glass", "metal"],
        2
    ),
    kind!(
        "toaster",
        [0.3, 0.2, 0.2],
        OnSurface,
        false,
        APPLIANCE,
        &["metal"],
        1
    ),
    kind!(
        "toilet",
        [0.4, 0.65, 0.75],
        AgainstWall,
        false,
        &["white"],
        &["ceramic"],
        1
    ),
    kind!(
        "towel",
        [0.5, 0.05, 0.7],
        WallMounted(90),
        false,
        &["white", "blue", "green", "red"],
        &["fabric"],
        2
    ),
    kind!(
        "trash can",
        [0.35, 0.35, 0.6],
        Floor,
        false,
        &["grey", "black", "white"],
        &["plastic", "metal"],
        1
    ),
    kind!(
        "tv",
        [1.2, 0.1, 0.7],
        WallMounted(110),
        false,
        &["black"],
        &["plastic"],
        1
    ),
    kind!(
        "vase",
        [0.15, 0.15, 0.3],
        OnSurface,
        false,
        &["white", "blue", "red", "clear"],
        &["ceramic", "glass"],
        2
    ),
    kind!(
        "washing machine",
        [0.6, 0.6, 0.85],
        AgainstWall,
        true,
        &["white"],
        &["metal"],
        1
    ),
];

/// A kind by name.
pub fn kind(name: &str) -> Option<&'static Kind> {
    KINDS.iter().find(|k| k.name == name)
}

/// RGB of a colour name (for rendering); grey for unknown names.
pub fn rgb(colour: &str) -> [u8; 3] {
    match colour {
        "red" => [200, 40, 40],
        "blue" => [40, 80, 200],
        "green" => [50, 160, 60],
        "yellow" => [230, 200, 40],
        "orange" => [240, 140, 30],
        "black" => [30, 30, 30],
        "white" => [235, 235, 235],
        "grey" => [130, 130, 130],
        "brown" => [120, 80, 40],
        "beige" => [215, 195, 155],
        "silver" => [190, 195, 200],
        "clear" => [180, 220, 230],
        _ => [128, 128, 128],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::stats::Stats;

    #[test]
    fn every_kind_is_in_the_statistics_and_is_plausible() {
        let stats = Stats::builtin();
        for k in KINDS {
            assert!(
                stats.get(k.name).is_some(),
                "{} is not in the HM3D table",
                k.name
            );
            assert!(k.size_m.iter().all(|s| *s > 0.0 && *s < 5.0), "{}", k.name);
            assert!(
                !k.colours.is_empty() && !k.materials.is_empty(),
                "{}",
                k.name
            );
        }
        let mut names: Vec<_> = KINDS.iter().map(|k| k.name).collect();
        names.sort();
        assert_eq!(
            names,
            KINDS.iter().map(|k| k.name).collect::<Vec<_>>(),
            "keep KINDS sorted"
        );
    }

    #[test]
    fn the_objectnav_goals_are_all_placeable() {
        for goal in ["chair", "bed", "plant", "toilet", "tv", "sofa"] {
            assert!(kind(goal).is_some(), "{goal}");
        }
    }
}
