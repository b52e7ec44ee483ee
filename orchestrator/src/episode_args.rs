//! `seeker run` flags that set up an episode (`--world`, `--target`, `--policy`, `--robot`,
//! `--seed`), each turned into the pipeline overrides it stands for.

use crate::pipeline::Pipeline;

/// Roles whose settings carry the robot description.
const ROBOT_ROLES: &[&str] = &["sim", "sensor_ingest", "bev_mapper", "local_planner"];
/// Role of the service whose `policy` setting `--policy` sets.
const RANKER_ROLE: &str = "candidate_ranker";

/// The episode flags of `seeker run`.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct EpisodeArgs {
    /// World spec for the simulator: `generated:<seed>`, `ros:<map.yaml>`, `ipa:<map.png>`.
    #[arg(long, value_name = "SPEC")]
    pub world: Option<String>,
    /// Target category (default: chosen by the seed among the world's reachable categories).
    #[arg(long, value_name = "CATEGORY")]
    pub target: Option<String>,
    /// Candidate ranker policy (nearest_frontier, random_frontier, intentnav, sysnav, strive).
    #[arg(long, value_name = "POLICY")]
    pub policy: Option<String>,
    /// Robot of every service (`wheeled`, `quadruped`, `humanoid` or a robot TOML).
    #[arg(long, value_name = "ROBOT")]
    pub robot: Option<String>,
    /// Seed of rooms, objects, target choice and sensor noise.
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
}

/// Why the flags do not fit the pipeline.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum EpisodeArgsError {
    /// A flag needs a service the pipeline does not have.
    #[error("{flag} needs a service of role {role:?} in the pipeline")]
    MissingService {
        flag: &'static str,
        role: &'static str,
    },
    /// A value holds characters an override cannot carry.
    #[error("{flag}: value {value:?} contains a quote, newline or '='")]
    BadValue { flag: &'static str, value: String },
}

fn quoted(flag: &'static str, v: &str) -> Result<String, EpisodeArgsError> {
    if v.contains(['"', '\n', '\\']) {
        return Err(EpisodeArgsError::BadValue {
            flag,
            value: v.to_owned(),
        });
    }
    Ok(format!("\"{v}\""))
}

impl EpisodeArgs {
    /// The `--set` overrides these flags stand for in `pipeline` (services found by role).
    pub fn overrides(&self, pipeline: &Pipeline) -> Result<Vec<String>, EpisodeArgsError> {
        let by_role = |role: &str| -> Vec<&str> {
            pipeline
                .services
                .iter()
                .filter(|(_, s)| s.role == role)
                .map(|(n, _)| n.as_str())
                .collect()
        };
        let sims = by_role("sim");
        let need_sim = |flag: &'static str| {
            if sims.is_empty() {
                Err(EpisodeArgsError::MissingService { flag, role: "sim" })
            } else {
                Ok(())
            }
        };
        let mut out = Vec::new();
        if let Some(w) = &self.world {
            need_sim("--world")?;
            let v = quoted("--world", w)?;
            out.extend(
                sims.iter()
                    .map(|s| format!("services.{s}.settings.world={v}")),
            );
        }
        if let Some(t) = &self.target {
            need_sim("--target")?;
            let v = quoted("--target", t)?;
            out.extend(
                sims.iter()
                    .map(|s| format!("services.{s}.settings.episode.target={v}")),
            );
        }
        if let Some(seed) = self.seed {
            need_sim("--seed")?;
            for s in &sims {
                out.push(format!("services.{s}.settings.seed={seed}"));
                out.push(format!("services.{s}.settings.world_config.seed={seed}"));
            }
        }
        if let Some(r) = &self.robot {
            let v = quoted("--robot", r)?;
            for (name, spec) in &pipeline.services {
                if ROBOT_ROLES.contains(&spec.role.as_str()) || spec.settings.contains_key("robot")
                {
                    out.push(format!("services.{name}.settings.robot={v}"));
                }
            }
        }
        if let Some(p) = &self.policy {
            let rankers = by_role(RANKER_ROLE);
            if rankers.is_empty() {
                return Err(EpisodeArgsError::MissingService {
                    flag: "--policy",
                    role: RANKER_ROLE,
                });
            }
            let v = quoted("--policy", p)?;
            out.extend(
                rankers
                    .iter()
                    .map(|s| format!("services.{s}.settings.policy={v}")),
            );
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const PIPE: &str = r#"
[services.sim]
role = "sim"
[services.mapper]
role = "bev_mapper"
[services.rec]
role = "recorder"
[services.ranker]
role = "candidate_ranker"
"#;

    fn pipeline(text: &str) -> Pipeline {
        Pipeline::parse(Path::new("p.toml"), text, &[]).unwrap()
    }

    #[test]
    fn each_flag_becomes_the_overrides_of_the_services_it_concerns() {
        let args = EpisodeArgs {
            world: Some("generated:7".into()),
            target: Some("chair".into()),
            policy: Some("intentnav".into()),
            robot: Some("quadruped".into()),
            seed: Some(3),
        };
        let o = args.overrides(&pipeline(PIPE)).unwrap();
        for want in [
            "services.sim.settings.world=\"generated:7\"",
            "services.sim.settings.episode.target=\"chair\"",
            "services.sim.settings.seed=3",
            "services.sim.settings.world_config.seed=3",
            "services.sim.settings.robot=\"quadruped\"",
            "services.mapper.settings.robot=\"quadruped\"",
            "services.ranker.settings.policy=\"intentnav\"",
        ] {
            assert!(o.iter().any(|x| x == want), "missing {want}: {o:?}");
        }
        assert!(!o.iter().any(|x| x.starts_with("services.rec.")), "{o:?}");
        // The overrides are valid for the pipeline.
        assert!(Pipeline::parse(Path::new("p.toml"), PIPE, &o).is_ok());
    }

    #[test]
    fn a_policy_without_a_ranker_and_odd_values_are_refused() {
        let p = pipeline("[services.sim]\nrole = \"sim\"\n");
        let policy = EpisodeArgs {
            policy: Some("strive".into()),
            ..EpisodeArgs::default()
        };
        assert_eq!(
            policy.overrides(&p).unwrap_err(),
            EpisodeArgsError::MissingService {
                flag: "--policy",
                role: "candidate_ranker"
            }
        );
        let quote = EpisodeArgs {
            target: Some("a\"b".into()),
            ..EpisodeArgs::default()
        };
        assert!(matches!(
            quote.overrides(&p),
            Err(EpisodeArgsError::BadValue { .. })
        ));
        let none = pipeline("[services.x]\nrole = \"recorder\"\n");
        let world = EpisodeArgs {
            world: Some("generated:1".into()),
            ..EpisodeArgs::default()
        };
        assert!(world.overrides(&none).is_err());
        assert!(EpisodeArgs::default().overrides(&none).unwrap().is_empty());
    }
}
