//! Policies by name: a spec `NAME` or `NAME:ARGUMENT` (a file, a model folder, inline JSON)
//! builds a policy. [`PolicyRegistry::builtin`] holds core's policies; crates with more (SMART
//! in `stopgo-model`, the page's loaded model) add theirs with [`PolicyRegistry::register`],
//! so the command line and the page parse names in one place.

use super::{ConstantSpeed, IdmParams, IdmPolicy, LogReplay, Policy, TokenNgram, TokenizedLog};
use std::path::Path;

/// Why an entry could not build its policy (the entry's own message).
pub type BuildError = Box<dyn std::error::Error + Send + Sync>;

/// Builds a policy from the spec's argument (`None` when the spec has no `:ARGUMENT`).
pub type Build = Box<dyn Fn(Option<&str>) -> Result<Box<dyn Policy>, BuildError> + Send + Sync>;

/// Whether a policy takes an argument, and what it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Argument {
    /// `NAME` only.
    None,
    /// `NAME` or `NAME:PLACEHOLDER`.
    Optional { placeholder: &'static str },
    /// `NAME:PLACEHOLDER` only; `what` says what it is ("a model directory").
    Required {
        placeholder: &'static str,
        what: &'static str,
    },
}

/// One named policy.
pub struct PolicyEntry {
    pub name: &'static str,
    /// Other names accepted for it.
    pub aliases: &'static [&'static str],
    pub argument: Argument,
    /// One line for listings.
    pub description: &'static str,
    build: Build,
}

impl PolicyEntry {
    pub fn new(
        name: &'static str,
        aliases: &'static [&'static str],
        argument: Argument,
        description: &'static str,
        build: impl Fn(Option<&str>) -> Result<Box<dyn Policy>, BuildError> + Send + Sync + 'static,
    ) -> Self {
        PolicyEntry {
            name,
            aliases,
            argument,
            description,
            build: Box::new(build),
        }
    }

    /// How a spec for it is written: `cv`, `idm[:PARAMS.json]`, `ngram:FILE`.
    pub fn usage(&self) -> String {
        match self.argument {
            Argument::None => self.name.to_string(),
            Argument::Optional { placeholder } => format!("{}[:{placeholder}]", self.name),
            Argument::Required { placeholder, .. } => format!("{}:{placeholder}", self.name),
        }
    }

    fn answers_to(&self, name: &str) -> bool {
        self.name == name || self.aliases.contains(&name)
    }
}

/// Why a spec gave no policy.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("unknown policy {spec:?}: expected {}", known.join(", "))]
    Unknown {
        spec: String,
        /// Usage of every registered policy (`cv`, `idm[:PARAMS.json]`, ...).
        known: Vec<String>,
    },
    #[error("policy `{name}` takes no argument (got {spec:?})")]
    UnexpectedArgument { name: String, spec: String },
    #[error("policy `{name}` needs {what}: `{usage}`")]
    MissingArgument {
        name: String,
        what: &'static str,
        usage: String,
    },
    #[error("policy {spec:?}: {source}")]
    Build {
        spec: String,
        #[source]
        source: BuildError,
    },
}

/// Named policies, looked up by name or alias.
#[derive(Default)]
pub struct PolicyRegistry {
    entries: Vec<PolicyEntry>,
}

impl PolicyRegistry {
    /// Core's policies: constant speed, IDM, log replay, the log through the vocabulary and
    /// the token n-gram.
    pub fn builtin() -> Self {
        let mut r = PolicyRegistry::default();
        r.register(PolicyEntry::new(
            "cv",
            &["constant_speed"],
            Argument::None,
            "constant speed along the current heading",
            |_| Ok(Box::new(ConstantSpeed)),
        ));
        r.register(PolicyEntry::new(
            "idm",
            &[],
            Argument::Optional {
                placeholder: "PARAMS.json",
            },
            "IDM car following on the map's lanes (SUMO defaults, or parameters of `stopgo \
             calibrate idm` from a file or inline JSON)",
            |arg| Ok(Box::new(IdmPolicy::new(idm_params(arg)?)?)),
        ));
        r.register(PolicyEntry::new(
            "log",
            &["log_replay"],
            Argument::None,
            "replays the logged future (the metric's ceiling)",
            |_| Ok(Box::new(LogReplay)),
        ));
        r.register(PolicyEntry::new(
            "log-via-vocab",
            &[],
            Argument::Required {
                placeholder: "VOCAB.json",
                what: "a vocabulary",
            },
            "the logged future tokenized and decoded back (the tokenizer's ceiling)",
            |arg| {
                let path = Path::new(arg.unwrap_or_default());
                Ok(Box::new(
                    TokenizedLog::load(path).map_err(|e| format!("reading the vocabulary: {e}"))?,
                ))
            },
        ));
        r.register(PolicyEntry::new(
            "ngram",
            &[],
            Argument::Required {
                placeholder: "FILE",
                what: "a file of `stopgo vocab ngram`",
            },
            "a token trigram (a floor for a learned model)",
            |arg| {
                let path = Path::new(arg.unwrap_or_default());
                Ok(Box::new(
                    TokenNgram::load(path).map_err(|e| format!("reading the n-gram: {e}"))?,
                ))
            },
        ));
        r
    }

    /// Adds an entry; one with the same name is replaced.
    pub fn register(&mut self, entry: PolicyEntry) {
        match self.entries.iter_mut().find(|e| e.name == entry.name) {
            Some(old) => *old = entry,
            None => self.entries.push(entry),
        }
    }

    /// The entries in registration order.
    pub fn entries(&self) -> &[PolicyEntry] {
        &self.entries
    }

    /// The policy of a spec `NAME` or `NAME:ARGUMENT`.
    pub fn build(&self, spec: &str) -> Result<Box<dyn Policy>, PolicyError> {
        match spec.split_once(':') {
            Some((name, arg)) => self.build_with(name, Some(arg), spec),
            None => self.build_with(spec, None, spec),
        }
    }

    /// The policy `name` with `argument` (the page passes them apart).
    pub fn build_parts(
        &self,
        name: &str,
        argument: Option<&str>,
    ) -> Result<Box<dyn Policy>, PolicyError> {
        let spec = match argument {
            Some(a) => format!("{name}:{a}"),
            None => name.to_string(),
        };
        self.build_with(name, argument, &spec)
    }

    fn build_with(
        &self,
        name: &str,
        arg: Option<&str>,
        spec: &str,
    ) -> Result<Box<dyn Policy>, PolicyError> {
        let Some(entry) = self.entries.iter().find(|e| e.answers_to(name)) else {
            return Err(PolicyError::Unknown {
                spec: spec.to_string(),
                known: self.entries.iter().map(PolicyEntry::usage).collect(),
            });
        };
        match (entry.argument, arg) {
            (Argument::None, Some(_)) => {
                return Err(PolicyError::UnexpectedArgument {
                    name: name.to_string(),
                    spec: spec.to_string(),
                });
            }
            (Argument::Required { what, .. }, None) => {
                return Err(PolicyError::MissingArgument {
                    name: entry.name.to_string(),
                    what,
                    usage: entry.usage(),
                });
            }
            _ => {}
        }
        (entry.build)(arg).map_err(|source| PolicyError::Build {
            spec: spec.to_string(),
            source,
        })
    }
}

/// IDM parameters from `None` (SUMO defaults), inline JSON (`{...}`) or a JSON file.
fn idm_params(arg: Option<&str>) -> Result<IdmParams, BuildError> {
    match arg.map(str::trim) {
        None => Ok(IdmParams::default()),
        Some(json) if json.starts_with('{') => {
            serde_json::from_str(json).map_err(|e| format!("IDM parameters: {e}").into())
        }
        Some(path) => IdmParams::from_json_file(Path::new(path))
            .map_err(|e| format!("reading IDM parameters: {e}").into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_names_build_and_arguments_are_checked() {
        let r = PolicyRegistry::builtin();
        for (spec, name) in [
            ("cv", "constant_speed"),
            ("constant_speed", "constant_speed"),
            ("idm", "idm"),
            (r#"idm:{"v0": 30.0}"#, "idm"),
            ("log", "log_replay"),
            ("log_replay", "log_replay"),
        ] {
            assert_eq!(r.build(spec).unwrap().name(), name, "{spec}");
        }
        assert!(matches!(
            r.build("cv:x"),
            Err(PolicyError::UnexpectedArgument { .. })
        ));
        for name in ["ngram", "log-via-vocab"] {
            let e = r.build(name).err().unwrap();
            assert!(matches!(e, PolicyError::MissingArgument { .. }), "{e}");
            assert!(e.to_string().contains(&format!("`{name}:")), "{e}");
        }
        let e = r
            .build("idm:/no/such/params.json")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("/no/such/params.json"), "{e}");
        assert!(r.build_parts("idm", Some("{not json")).is_err());
    }

    #[test]
    fn an_unknown_name_lists_the_known_ones_including_added_entries() {
        let mut r = PolicyRegistry::builtin();
        r.register(PolicyEntry::new(
            "smart",
            &[],
            Argument::Required {
                placeholder: "MODEL_DIR",
                what: "a model directory",
            },
            "a stand-in",
            |_| Ok(Box::new(ConstantSpeed)),
        ));
        let Err(PolicyError::Unknown { spec, known }) = r.build("sumo") else {
            panic!("sumo is not a policy");
        };
        assert_eq!(spec, "sumo");
        assert_eq!(
            known,
            [
                "cv",
                "idm[:PARAMS.json]",
                "log",
                "log-via-vocab:VOCAB.json",
                "ngram:FILE",
                "smart:MODEL_DIR"
            ]
        );
        assert_eq!(r.build("smart:x").unwrap().name(), "constant_speed");
        let e = r.build("smart").err().unwrap().to_string();
        assert!(e.contains("needs a model directory"), "{e}");
    }
}
