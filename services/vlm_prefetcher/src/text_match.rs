//! Open-vocabulary matching of a target name (`"couch"`, `"potted plants"`, `"TV monitor"`) to
//! the categories of the object–room statistics: exact match after normalisation (case, `_`/`-`,
//! plural endings), then a synonym list, then — where a sentence-embedding model is loaded
//! ([`Embedder`]; all-MiniLM-L6-v2 with the `minilm` feature) — the cosine of the embeddings,
//! and last character-trigram TF-IDF cosine similarity (which also catches misspellings).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// How a name was matched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Equal after normalisation.
    Exact,
    /// Through the synonym list.
    Synonym,
    /// Character-trigram TF-IDF cosine similarity.
    Trigram,
    /// Cosine similarity of sentence embeddings.
    Embedding,
}

/// A match of a name to a table category.
#[derive(Debug, Clone, PartialEq)]
pub struct Match {
    /// Index into the category list the matcher was built from.
    pub index: usize,
    pub category: String,
    /// 1 for exact and synonym matches, the cosine for trigram and embedding matches.
    pub score: f32,
    pub method: Method,
    /// The embedding model of an [`Method::Embedding`] match.
    pub model: Option<Arc<str>>,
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
            Method::Embedding => format!(
                "'{asked}' matched '{}' by {} embedding similarity {:.2}",
                self.category,
                self.model.as_deref().unwrap_or("sentence"),
                self.score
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

/// A sentence-embedding model.
pub trait Embedder: Send + Sync {
    /// The model's name, for answer reasons (`"all-MiniLM-L6-v2"`).
    fn name(&self) -> &str;
    /// One unit-length embedding per text, in order.
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, String>;
}

/// Names embedded once and remembered (detector labels and targets repeat every frame); beyond
/// this many the memo starts over rather than grow.
const EMBED_MEMO: usize = 4096;

/// The embedding stage of a matcher.
#[derive(Clone)]
struct Embeddings {
    model: Arc<dyn Embedder>,
    name: Arc<str>,
    /// Per category, its unit embedding.
    categories: Vec<Vec<f32>>,
    /// Normalised name → its embedding (`None`: the model failed on it once).
    memo: Arc<Mutex<HashMap<String, Option<Vec<f32>>>>>,
    min_similarity: f32,
}

impl std::fmt::Debug for Embeddings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Embeddings")
            .field("model", &self.name)
            .field("categories", &self.categories.len())
            .field("min_similarity", &self.min_similarity)
            .finish()
    }
}

impl Embeddings {
    /// The embedding of `name` (normalised), from the memo or the model.
    fn of(&self, name: &str) -> Option<Vec<f32>> {
        let mut memo = self.memo.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(v) = memo.get(name) {
            return v.clone();
        }
        let v = match self.model.embed(&[name]) {
            Ok(mut v) if v.len() == 1 => Some(v.remove(0)),
            Ok(v) => {
                tracing::warn!(name, got = v.len(), "embedding model gave no single vector");
                None
            }
            Err(e) => {
                tracing::warn!(name, error = %e, "embedding model failed; trigram matching only");
                None
            }
        };
        if memo.len() >= EMBED_MEMO {
            memo.clear();
        }
        memo.insert(name.to_owned(), v.clone());
        v
    }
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
    embeddings: Option<Embeddings>,
}

/// Least embedding cosine for a label to count as the target itself in [`Matcher::same`]
/// (a detected "coffee machine" for "espresso machine"), above the least cosine of a match.
const SAME_MIN_EMBEDDING: f32 = 0.8;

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
            embeddings: None,
        }
    }

    /// The same matcher with an embedding stage: every category is embedded now (in batches),
    /// names later on first use. A name matches by embedding when its best cosine reaches
    /// `min_similarity`; below that the trigram stage still applies.
    pub fn with_embedder(
        mut self,
        model: Arc<dyn Embedder>,
        min_similarity: f32,
    ) -> Result<Self, String> {
        let names: Vec<String> = self.categories.iter().map(|c| normalise(c)).collect();
        let mut categories = Vec::with_capacity(names.len());
        for batch in names.chunks(64) {
            let refs: Vec<&str> = batch.iter().map(String::as_str).collect();
            let v = model.embed(&refs)?;
            if v.len() != refs.len() {
                return Err(format!(
                    "embedding model gave {} vectors for {} texts",
                    v.len(),
                    refs.len()
                ));
            }
            categories.extend(v);
        }
        let name: Arc<str> = model.name().into();
        self.embeddings = Some(Embeddings {
            model,
            name,
            categories,
            memo: Arc::default(),
            min_similarity,
        });
        Ok(self)
    }

    /// The embedding model's name, when the matcher has one.
    pub fn embedding_model(&self) -> Option<&str> {
        self.embeddings.as_ref().map(|e| &*e.name)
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
            model: None,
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
        if let Some(e) = &self.embeddings
            && let Some(q) = e.of(&n)
        {
            let best = e
                .categories
                .iter()
                .enumerate()
                .map(|(i, v)| (i, dot(&q, v)))
                .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
            if let Some((i, score)) = best
                && score >= e.min_similarity
            {
                return Some(Match {
                    model: Some(e.name.clone()),
                    ..hit(i, Method::Embedding, score)
                });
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
        let firm = |m: &Match| match m.method {
            Method::Exact | Method::Synonym => true,
            Method::Embedding => m.score >= SAME_MIN_EMBEDDING,
            Method::Trigram => false,
        };
        match (self.find(label), self.find(target)) {
            (Some(a), Some(b)) => a.index == b.index && firm(&a) && firm(&b),
            _ => false,
        }
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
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

    /// A concept embedder: a text's vector is its concept axis (one-hot), so "espresso machine"
    /// lands on "coffee maker"'s axis; texts it does not know share an axis no category has.
    struct Concepts {
        calls: std::sync::atomic::AtomicUsize,
        fail_on: &'static str,
    }

    impl Embedder for Concepts {
        fn name(&self) -> &str {
            "concepts"
        }
        fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, String> {
            self.calls
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            texts
                .iter()
                .map(|t| {
                    if *t == self.fail_on {
                        return Err("model refused".to_owned());
                    }
                    let axis = if t.contains("espresso") || *t == "coffee maker" {
                        0
                    } else if t.contains("sofa") || t.contains("couch") {
                        1
                    } else if *t == "kettle" {
                        2
                    } else if *t == "table" {
                        3
                    } else {
                        6
                    };
                    let mut v = vec![0.0; 8];
                    v[axis] = 1.0;
                    if *t == "espresso maker" {
                        // Close to the coffee maker, not the same object.
                        v[0] = 0.6;
                        v[7] = 0.8;
                    }
                    Ok(v)
                })
                .collect()
        }
    }

    fn concepts(fail_on: &'static str) -> Arc<Concepts> {
        Arc::new(Concepts {
            calls: Default::default(),
            fail_on,
        })
    }

    #[test]
    fn an_embedder_matches_names_the_trigrams_miss_and_says_so() {
        let cats: Vec<String> = ["coffee maker", "kettle", "sofa", "table"]
            .map(String::from)
            .to_vec();
        let plain = Matcher::new(&cats);
        assert_eq!(plain.find("espresso machine"), None, "no trigram match");
        let model = concepts("");
        let m = Matcher::new(&cats)
            .with_embedder(model.clone(), 0.5)
            .unwrap();
        assert_eq!(m.embedding_model(), Some("concepts"));
        let e = m.find("Espresso machines").unwrap();
        assert_eq!(
            (e.category.as_str(), e.method),
            ("coffee maker", Method::Embedding)
        );
        assert!((e.score - 1.0).abs() < 1e-6);
        let why = e.describe("espresso machine");
        assert!(why.contains("concepts embedding similarity 1.00"), "{why}");
        // Exact names never ask the model; a repeated name is answered from the memo.
        let before = model.calls.load(std::sync::atomic::Ordering::Relaxed);
        assert_eq!(m.find("kettle").unwrap().method, Method::Exact);
        m.find("espresso machine").unwrap();
        assert_eq!(
            model.calls.load(std::sync::atomic::Ordering::Relaxed),
            before
        );
        // Misspellings the model does not place still fall through to the trigrams.
        assert_eq!(m.find("kettel").unwrap().method, Method::Trigram);
        // A close but weaker embedding match finds the category, yet is not the object itself.
        let near = m.find("espresso maker").unwrap();
        assert_eq!(
            (near.category.as_str(), near.method),
            ("coffee maker", Method::Embedding)
        );
        assert!(m.same("coffee maker", "espresso machine"));
        assert!(!m.same("coffee maker", "espresso maker"));
    }

    #[test]
    fn a_failing_embedder_leaves_the_trigram_stage_and_a_bad_one_is_refused() {
        let cats: Vec<String> = ["sofa", "table"].map(String::from).to_vec();
        let m = Matcher::new(&cats)
            .with_embedder(concepts("tabel"), 0.5)
            .unwrap();
        let t = m.find("tabel").unwrap();
        assert_eq!((t.category.as_str(), t.method), ("table", Method::Trigram));
        assert!(
            Matcher::new(&cats)
                .with_embedder(concepts("sofa"), 0.5)
                .is_err()
        );
        struct Short;
        impl Embedder for Short {
            fn name(&self) -> &str {
                "short"
            }
            fn embed(&self, _: &[&str]) -> Result<Vec<Vec<f32>>, String> {
                Ok(vec![])
            }
        }
        let err = Matcher::new(&cats)
            .with_embedder(Arc::new(Short), 0.5)
            .unwrap_err();
        assert!(err.contains("0 vectors for 2 texts"), "{err}");
    }

    #[test]
    fn labels_are_the_same_object_through_synonyms_only() {
        let m = matcher();
        assert!(m.same("tv", "television"));
        assert!(m.same("Chairs", "chair"));
        assert!(!m.same("chair", "table"));
    }
}
