//! Scene fixtures shared by the rendering tests.

/// A white wall 6 m ahead with a black panel 0.5 m in front of it covering everything
/// left of world y = `edge_y`; ambient light 1 only, so white is exactly full scale.
pub fn edge_scene_toml(edge_y: f64) -> String {
    format!(
        r#"
        [lighting]
        sun_intensity = 0
        ambient_intensity = 1
        [[billboard]]
        pose = {{ position_m = [6, 0, -10], yaw_deg = 90 }}
        size_m = [40, 30]
        material = {{ texture = "plain" }}
        [[billboard]]
        pose = {{ position_m = [5.5, {c}, -10], yaw_deg = 90 }}
        size_m = [20, 30]
        material = {{ texture = "plain", tint = [0, 0, 0] }}
        "#,
        c = edge_y + 10.0
    )
}
