//! Every role `seeker service <role>` can play.

use seeker_runtime::ServiceMain;

/// Roles by name: the navigation services as they land, and the fixtures.
pub fn roles() -> Vec<(&'static str, ServiceMain)> {
    let mut roles: Vec<(&'static str, ServiceMain)> = vec![
        ("sim", seeker_sim::service::main),
        ("sensor_ingest", seeker_sensor_ingest::main),
        ("bev_mapper", seeker_bev_mapper::main),
        ("candidate_ranker", seeker_candidate_ranker::main),
        ("scene_graph", seeker_scene_graph::main),
        ("local_planner", seeker_local_planner::main),
        ("recorder", seeker_recorder::main),
        ("replay", seeker_recorder::replay::main),
        ("vlm_prefetcher", seeker_vlm_prefetcher::main),
    ];
    roles.extend_from_slice(seeker_fixtures::ROLES);
    roles
}

/// The entry point of `role`.
pub fn find(role: &str) -> Option<ServiceMain> {
    roles()
        .into_iter()
        .find(|(n, _)| *n == role)
        .map(|(_, f)| f)
}
