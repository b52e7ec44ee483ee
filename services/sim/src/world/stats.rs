//! Object–room statistics: how often each object category occurs in each room type, counted over
//! the HM3D-Semantics scenes (the commonsense prior the thesis' systems reason with).
//!
//! The source CSV (`Per_Category_Region_Per_Cat_Votes.csv`, 1624 categories) is reduced by
//! [`derive`] (`seeker world derive-stats`) to the categories seen at least `min_votes` times in a
//! known room type, and the result is committed as `configs/semantics/hm3d_object_room.tsv`, so a
//! fresh clone generates worlds without the source data. The embedded reasoner reads the same table.

use std::fmt::Write as _;

/// The room types the statistics distinguish, in table column order.
pub const ROOM_TYPES: [&str; 10] = [
    "bathroom",
    "bedroom",
    "dining room",
    "garage",
    "hallway",
    "kitchen",
    "laundry room",
    "living room",
    "office",
    "rec room",
];

/// Index of "hallway" in [`ROOM_TYPES`]: the one type a room's shape tells.
pub const HALLWAY: usize = 4;

/// Column names of the source CSV for [`ROOM_TYPES`], in the same order.
const SOURCE_COLUMNS: [&str; 10] = [
    "Bathroom",
    "Bedroom",
    "Dining room",
    "Garage",
    "Hall/stairwell",
    "Kitchen",
    "Laundry room",
    "Living room",
    "Office",
    "Rec room",
];

/// Votes a category needs to enter the committed table.
pub const DEFAULT_MIN_VOTES: u64 = 20;

/// The committed table.
pub const BUILTIN_TABLE: &str = include_str!("../../../../configs/semantics/hm3d_object_room.tsv");

/// Why a statistics table could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StatsError {
    /// A header column is missing.
    #[error("missing column {0:?}")]
    MissingColumn(String),
    /// A line has too few fields or a non-numeric count.
    #[error("line {line}: {message}")]
    BadLine { line: usize, message: String },
}

/// One category's counts per room type.
#[derive(Debug, Clone, PartialEq)]
pub struct CategoryStats {
    pub category: String,
    pub instances: u64,
    /// Regions of each [`ROOM_TYPES`] entry the category was seen in.
    pub votes: [u64; 10],
}

impl CategoryStats {
    /// Votes over all known room types.
    pub fn total(&self) -> u64 {
        self.votes.iter().sum()
    }

    /// P(room type | category), from the votes.
    pub fn room_share(&self, room: usize) -> f64 {
        let t = self.total();
        if t == 0 {
            0.0
        } else {
            self.votes[room] as f64 / t as f64
        }
    }
}

/// The whole table.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    pub categories: Vec<CategoryStats>,
}

/// Index of a room type by name (`"living room"`), case-insensitive.
pub fn room_index(name: &str) -> Option<usize> {
    ROOM_TYPES.iter().position(|r| r.eq_ignore_ascii_case(name))
}

/// Splits one CSV line, honouring double quotes.
fn csv_fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Reduces the source CSV to the committed TSV: categories with at least `min_votes` votes in known
/// room types, sorted by name.
pub fn derive(csv: &str, min_votes: u64) -> Result<String, StatsError> {
    let mut lines = csv.lines();
    let header = csv_fields(lines.next().unwrap_or_default());
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| StatsError::MissingColumn(name.to_owned()))
    };
    let cat_col = col("Category Tag")?;
    let inst_col = col("# of Instances")?;
    let room_cols: Vec<usize> = SOURCE_COLUMNS
        .iter()
        .map(|c| col(c))
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f = csv_fields(line);
        let get = |c: usize| -> Result<u64, StatsError> {
            let v = f.get(c).ok_or_else(|| StatsError::BadLine {
                line: i + 2,
                message: "too few fields".into(),
            })?;
            v.trim()
                .parse::<f64>()
                .map(|x| x as u64)
                .map_err(|_| StatsError::BadLine {
                    line: i + 2,
                    message: format!("not a number: {v:?}"),
                })
        };
        let mut votes = [0u64; 10];
        for (k, &c) in room_cols.iter().enumerate() {
            votes[k] = get(c)?;
        }
        let category = f
            .get(cat_col)
            .map(|s| s.trim().to_lowercase())
            .unwrap_or_default();
        if category.is_empty() || category.contains('\t') {
            continue;
        }
        let row = CategoryStats {
            category,
            instances: get(inst_col)?,
            votes,
        };
        if row.total() >= min_votes {
            rows.push(row);
        }
    }
    rows.sort_by(|a, b| a.category.cmp(&b.category));
    rows.dedup_by(|a, b| a.category == b.category);
    let mut out = String::new();
    out.push_str("# Object–room co-occurrence counts derived from HM3D-Semantics.\n");
    out.push_str(
        "# Source: Per_Category_Region_Per_Cat_Votes.csv of the ASCENT project (MIT licence),\n",
    );
    out.push_str("# computed on HM3D-Semantics (Matterport terms of use). Derived with\n");
    let _ = writeln!(
        out,
        "# `seeker world derive-stats <csv> --min-votes {min_votes}`: categories with at least"
    );
    out.push_str(
        "# that many region votes in the ten known room types. Columns: category, instances,\n",
    );
    out.push_str("# then regions of each room type in which the category occurs.\n");
    out.push_str("category\tinstances");
    for r in ROOM_TYPES {
        let _ = write!(out, "\t{r}");
    }
    out.push('\n');
    for r in &rows {
        let _ = write!(out, "{}\t{}", r.category, r.instances);
        for v in r.votes {
            let _ = write!(out, "\t{v}");
        }
        out.push('\n');
    }
    Ok(out)
}

impl Stats {
    /// The committed table.
    pub fn builtin() -> Self {
        Self::parse(BUILTIN_TABLE).expect("the committed statistics table parses")
    }

    /// Parses a table written by [`derive`].
    pub fn parse(tsv: &str) -> Result<Self, StatsError> {
        let mut categories = Vec::new();
        let mut header_seen = false;
        for (i, line) in tsv.lines().enumerate() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            if !header_seen {
                header_seen = true;
                if !line.starts_with("category\t") {
                    return Err(StatsError::MissingColumn("category".into()));
                }
                continue;
            }
            let f: Vec<&str> = line.split('\t').collect();
            if f.len() != 12 {
                return Err(StatsError::BadLine {
                    line: i + 1,
                    message: format!("{} fields, expected 12", f.len()),
                });
            }
            let num = |s: &str| {
                s.parse::<u64>().map_err(|_| StatsError::BadLine {
                    line: i + 1,
                    message: format!("not a count: {s:?}"),
                })
            };
            let mut votes = [0u64; 10];
            for k in 0..10 {
                votes[k] = num(f[2 + k])?;
            }
            categories.push(CategoryStats {
                category: f[0].to_owned(),
                instances: num(f[1])?,
                votes,
            });
        }
        Ok(Self { categories })
    }

    /// A category's row.
    pub fn get(&self, category: &str) -> Option<&CategoryStats> {
        self.categories
            .binary_search_by(|c| c.category.as_str().cmp(category))
            .ok()
            .map(|i| &self.categories[i])
    }

    /// P(category seen | room type) over `candidates`, normalised (the placement prior).
    pub fn weights_in_room(&self, room: usize, candidates: &[&str]) -> Vec<f64> {
        candidates
            .iter()
            .map(|c| self.get(c).map(|s| s.votes[room] as f64).unwrap_or(0.0))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str = "Category Tag,# of Scenes,# of Regions,Regions per Scene,# of Instances,Mean Instances per Scene,Mean Instances per Region,GT Name (if specified),Bathroom,Bedroom,Dining room,Garage,Hall/stairwell,Kitchen,Laundry room,Living room,Office,Rec room,Unknown room\n\
toilet,10,12,1.2,30,3.0,2.5,bathroom,2780,34,0,0,7,14,16,4,11,0,8128\n\
\"rare, thing\",1,1,1,1,1,1,,1,0,0,0,0,0,0,0,0,0,5\n";

    #[test]
    fn hallway_indexes_its_room_type() {
        assert_eq!(ROOM_TYPES[HALLWAY], "hallway");
        assert_eq!(room_index("Hallway"), Some(HALLWAY));
    }

    #[test]
    fn derive_keeps_supported_categories_and_round_trips() {
        let tsv = derive(CSV, 5).unwrap();
        let s = Stats::parse(&tsv).unwrap();
        assert_eq!(s.categories.len(), 1);
        let t = s.get("toilet").unwrap();
        assert_eq!(t.votes[0], 2780);
        assert!(t.room_share(0) > 0.9);
        assert_eq!(room_index("Living Room"), Some(7));
    }

    #[test]
    fn a_malformed_table_is_refused_with_its_line() {
        let err = Stats::parse("category\tinstances\na\tb\n").unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
        assert!(derive("nothing,here\n", 1).is_err());
    }

    #[test]
    fn the_builtin_table_knows_the_objectnav_goals_where_they_belong() {
        let s = Stats::builtin();
        assert!(s.categories.len() > 300);
        let room_of = |c: &str| {
            let row = s.get(c).unwrap_or_else(|| panic!("{c} missing"));
            ROOM_TYPES[(0..10).max_by_key(|&r| row.votes[r]).unwrap()]
        };
        assert_eq!(room_of("toilet"), "bathroom");
        assert_eq!(room_of("bed"), "bedroom");
        assert_eq!(room_of("refrigerator"), "kitchen");
        assert_eq!(room_of("sofa"), "living room");
    }

    #[test]
    fn the_committed_table_is_what_the_tool_derives_from_the_source() {
        let src = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/semantics/ascent_hm3d/Per_Category_Region_Per_Cat_Votes.csv"
        );
        let Ok(csv) = std::fs::read_to_string(src) else {
            eprintln!("skipping: {src} not present");
            return;
        };
        assert_eq!(
            derive(&csv, DEFAULT_MIN_VOTES).unwrap(),
            BUILTIN_TABLE,
            "re-run `seeker world derive-stats`"
        );
    }
}
