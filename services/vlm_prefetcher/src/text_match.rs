//! Open-vocabulary matching of a target name (`"couch"`, `"potted plants"`, `"TV monitor"`) to
//! the categories of the object–room statistics: exact match after normalisation (case, `_`/`-`,
//! plural endings), then a synonym list, then character-trigram TF-IDF cosine similarity.

use std::collections::HashMap;

/// How a name was matched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Equal after normalisation.
    Exact,
    /// Through the synonym list.
    Synonym,
    /// Character-trigram TF-IDF cosine similarity.
    Trigram,
}

/// A match of a name to a table category.
#[derive(Debug, Clone, PartialEq)]
pub struct Match {
    /// Index into the category list the matcher was built from.
    pub index: usize,
    pub category: String,
    /// 1 for exact and synonym matches, the cosine for trigram matches.
    pub score: f32,
    pub method: Method,
}

impl Match {
    /// One phrase for answer reasons: `"couch → sofa (synonym)"`.
    pub fn describe(&self, asked: &str) -> String {
        match self.method {
            Method::Exact => format!("'{asked}' is table category '{}'", self.category),
            Method::Synonym => format!("'{asked}' matched '{}' by synonym", self.category),
            Method::Trigram => format!(
                "'{asked}' matched '{}' by trigram similarity {:.2}",
                self.category, self.score
            ),
        }
    }
}

/// Synonyms: (word as asked, table category). Only pairs whose category is in the table apply.
const SYNONYMS: &[(&str, &str)] = &[
    ("couch", "sofa"),
    ("settee", "sofa"),
    ("television", "tv"),
    ("tv monitor", "tv"),
    ("monitor", "tv"),
    ("fridge", "refrigerator"),
    ("potted plant", "plant"),
    ("houseplant", "plant"),
    ("flower pot", "plant"),
    ("wc", "toilet"),
    ("loo", "toilet"),
    ("commode", "toilet"),
    ("dining table", "table"),
    ("armchair", "armchair"),
    ("seat", "chair"),
    ("stool", "chair"),
    ("bathtub", "bathtub"),
    ("tub", "bathtub"),
    ("cooker", "stove"),
    ("range", "stove"),
    ("bedside table", "nightstand"),
    ("night stand", "nightstand"),
    ("bookcase", "bookshelf"),
    ("washer", "washing machine"),
    ("dryer", "clothes dryer"),
    ("laptop computer", "laptop"),
    ("mug", "cup"),
];

/// Lower case, `_` and `-` as spaces, single spaces, and a plural ending removed from the last word.
pub fn normalise(s: &str) -> String {
    let lower: String = s
        .trim()
        .chars()
        .map(|c| {
            if c == '_' || c == '-' {
                ' '
            } else {
                c.to_ascii_lowercase()
            }
        })
        .collect();
    let mut words: Vec<String> = lower.split_whitespace().map(str::to_owned).collect();
    if let Some(last) = words.last_mut() {
        *last = singular(last);
    }
    words.join(" ")
}

fn singular(w: &str) -> String {
    if w.len() > 4 && w.ends_with("ies") {
        format!("{}y", &w[..w.len() - 3])
    } else if w.len() > 4
        && (w.ends_with("ches") || w.ends_with("shes") || w.ends_with("sses") || w.ends_with("xes"))
    {
        w[..w.len() - 2].to_owned()
    } else if w.len() > 3 && w.ends_with('s') && !w.ends_with("ss") && !w.ends_with("us") {
        w[..w.len() - 1].to_owned()
    } else {
        w.to_owned()
    }
}

fn trigrams(s: &str) -> Vec<String> {
    let padded: Vec<char> = format!("  {s} ").chars().collect();
    padded.windows(3).map(|w| w.iter().collect()).collect()
}

/// A matcher over a fixed category list.
#[derive(Debug, Clone)]
pub struct Matcher {
    categories: Vec<String>,
    normalised: HashMap<String, usize>,
    idf: HashMap<String, f32>,
    /// Per category: sparse TF-IDF vector (trigram → weight), L2-normalised.
    vectors: Vec<HashMap<String, f32>>,
    /// Least cosine a trigram match needs.
    pub min_similarity: f32,
}

impl Matcher {
    /// A matcher over `categories` (the table's category names).
    pub fn new(categories: &[String]) -> Self {
        let normalised = categories
            .iter()
            .enumerate()
            .map(|(i, c)| (normalise(c), i))
            .collect();
        let mut df: HashMap<String, u32> = HashMap::new();
        let grams: Vec<Vec<String>> = categories.iter().map(|c| trigrams(&normalise(c))).collect();
        for g in &grams {
            let mut uniq = g.clone();
            uniq.sort();
            uniq.dedup();
            for t in uniq {
                *df.entry(t).or_default() += 1;
            }
        }
        let n = categories.len().max(1) as f32;
        let idf: HashMap<String, f32> = df
            .into_iter()
            .map(|(t, d)| (t, (1.0 + n / d as f32).ln()))
            .collect();
        let vectors = grams.iter().map(|g| vector(g, &idf)).collect();
        Self {
            categories: categories.to_vec(),
            normalised,
            idf,
            vectors,
            min_similarity: 0.45,
        }
    }

    /// The best table category for `name`, or `None` when nothing is similar enough.
    pub fn find(&self, name: &str) -> Option<Match> {
        let n = normalise(name);
        if n.is_empty() {
            return None;
        }
        let hit = |index: usize, method, score| Match {
            index,
            category: self.categories[index].clone(),
            score,
            method,
        };
        if let Some(&i) = self.normalised.get(&n) {
            return Some(hit(i, Method::Exact, 1.0));
        }
        for (word, cat) in SYNONYMS {
            if normalise(word) == n
                && let Some(&i) = self.normalised.get(&normalise(cat))
            {
                return Some(hit(i, Method::Synonym, 1.0));
            }
        }
        let q = vector(&trigrams(&n), &self.idf);
        let (best, score) = self
            .vectors
            .iter()
            .enumerate()
            .map(|(i, v)| (i, cosine(&q, v)))
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))?;
        (score >= self.min_similarity).then(|| hit(best, Method::Trigram, score))
    }

    /// True when `label` (a detector or scene-graph category) names the same thing as `target`.
    pub fn same(&self, label: &str, target: &str) -> bool {
        let (l, t) = (normalise(label), normalise(target));
        if l == t {
            return true;
        }
        match (self.find(label), self.find(target)) {
            (Some(a), Some(b)) => a.index == b.index && a.method != Method::Trigram,
            _ => false,
        }
    }
}

fn vector(grams: &[String], idf: &HashMap<String, f32>) -> HashMap<String, f32> {
    let mut v: HashMap<String, f32> = HashMap::new();
    for g in grams {
        // Unknown trigrams weigh like the rarest known ones.
        *v.entry(g.clone()).or_default() += idf.get(g).copied().unwrap_or(1.0);
    }
    let norm = v.values().map(|w| w * w).sum::<f32>().sqrt().max(1e-9);
    for w in v.values_mut() {
        *w /= norm;
    }
    v
}

fn cosine(a: &HashMap<String, f32>, b: &HashMap<String, f32>) -> f32 {
    let (small, large) = if a.len() < b.len() { (a, b) } else { (b, a) };
    small
        .iter()
        .filter_map(|(k, w)| large.get(k).map(|x| w * x))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_sim::world::stats::Stats;

    fn matcher() -> Matcher {
        let stats = Stats::builtin();
        let cats: Vec<String> = stats
            .categories
            .iter()
            .map(|c| c.category.clone())
            .collect();
        Matcher::new(&cats)
    }

    #[test]
    fn normalisation_folds_case_separators_and_plurals() {
        assert_eq!(normalise("  Potted_Plants "), "potted plant");
        assert_eq!(normalise("Bookshelves"), "bookshelve");
        assert_eq!(normalise("benches"), "bench");
        assert_eq!(normalise("glass"), "glass");
        assert_eq!(normalise("batteries"), "battery");
    }

    #[test]
    fn table_names_match_exactly_and_synonyms_by_list() {
        let m = matcher();
        let e = m.find("Toilets").unwrap();
        assert_eq!((e.category.as_str(), e.method), ("toilet", Method::Exact));
        let s = m.find("couch").unwrap();
        assert_eq!(s.method, Method::Exact, "couch is itself a table category");
        let f = m.find("fridge").unwrap();
        assert_eq!(f.method, Method::Exact);
        let t = m.find("television").unwrap();
        assert_eq!((t.category.as_str(), t.method), ("tv", Method::Synonym));
        assert!(t.describe("television").contains("synonym"));
    }

    #[test]
    fn unknown_names_match_by_trigram_similarity_or_not_at_all() {
        let m = matcher();
        let r = m.find("refrigerater").unwrap();
        assert_eq!(r.method, Method::Trigram);
        assert!(r.category.starts_with("refrigerator"), "{r:?}");
        assert!(r.describe("refrigerater").contains("trigram"));
        assert_eq!(m.find("zzqx"), None);
        assert_eq!(m.find(""), None);
    }

    #[test]
    fn labels_are_the_same_object_through_synonyms_only() {
        let m = matcher();
        assert!(m.same("tv", "television"));
        assert!(m.same("Chairs", "chair"));
        assert!(!m.same("chair", "table"));
    }
}
