// World passes: sun shadow map (depth only), sky, and lit textured geometry.
// Radiance model (linear): albedo * tint * (ambient + fill * max(n·f, 0)
//     + sun * max(n·l, 0) * shadow * cloud).

struct Globals {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    // xyz: unit vector towards the sun; w: sun intensity.
    sun: vec4<f32>,
    // xyz: unit vector towards the shadowless fill light (indoor lamps); w: intensity.
    fill: vec4<f32>,
    // x: ambient intensity, y: sky intensity, z: simulated time (s, for leaves in the
    // wind), w: sub-frame weight.
    light: vec4<f32>,
    // y: cloud tiles per metre, z: darkness, w: 1 if clouds.
    cloud: vec4<f32>,
    // xy: drift of the cloud field, metres.
    cloud_offset: vec4<f32>,
    zenith: vec4<f32>,
    horizon: vec4<f32>,
    // Camera basis in the world, for sky rays; w of right/down: tan of the half fields.
    cam_right: vec4<f32>,
    cam_down: vec4<f32>,
    cam_fwd: vec4<f32>,
};

struct Model {
    world_from_model: mat4x4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(1) @binding(0) var<uniform> m: Model;
@group(2) @binding(0) var albedo: texture_2d_array<f32>;
@group(2) @binding(1) var albedo_sampler: sampler;
@group(2) @binding(2) var shadow_map: texture_depth_2d;
@group(2) @binding(3) var shadow_sampler: sampler_comparison;
// How much of each ground point a cloud covers: one tile of the drifting field.
@group(2) @binding(4) var cloud_cover: texture_2d<f32>;
@group(2) @binding(5) var cloud_sampler: sampler;

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) tint: vec3<f32>,
    @location(4) layer: u32,
    // A leaf in the wind stands at position + flutter.xyz * sin(rate * t + flutter.w);
    // zero for everything else (geometry.rs, `Vertex`).
    @location(5) flutter: vec4<f32>,
    @location(6) flutter_rate: f32,
};

fn model_position(v: VsIn) -> vec4<f32> {
    let s = sin(v.flutter_rate * g.light.z + v.flutter.w);
    return vec4<f32>(v.position + v.flutter.xyz * s, 1.0);
}

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    // World x, y: where the cloud field is looked up.
    @location(0) ground: vec2<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) tint: vec3<f32>,
    @location(4) @interpolate(flat) layer: u32,
    // Position in the sun's clip space: affine in the world position (the sun's view is
    // orthographic), so interpolating it is exact and saves a matrix per pixel.
    @location(5) light: vec3<f32>,
};

@vertex
fn vs_shadow(v: VsIn) -> @builtin(position) vec4<f32> {
    let world = m.world_from_model * model_position(v);
    return g.light_view_proj * world;
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    var o: VsOut;
    let world = m.world_from_model * model_position(v);
    o.clip = g.view_proj * world;
    o.ground = world.xy;
    o.normal = (m.world_from_model * vec4<f32>(v.normal, 0.0)).xyz;
    o.uv = v.uv;
    o.tint = v.tint;
    o.layer = v.layer;
    o.light = (g.light_view_proj * world).xyz;
    return o;
}

// Fraction of the sun that reaches a point through the clouds.
fn cloud_transmission(ground: vec2<f32>) -> f32 {
    if g.cloud.w < 0.5 {
        return 1.0;
    }
    // Cloud shadows are cast along the sun ray onto the ground plane.
    let uv = (ground - g.cloud_offset.xy) * g.cloud.y;
    return 1.0 - g.cloud.z * textureSampleLevel(cloud_cover, cloud_sampler, uv, 0.0).r;
}

fn sun_visibility(lp: vec3<f32>, n: vec3<f32>) -> f32 {
    let uv = vec2<f32>(lp.x * 0.5 + 0.5, 0.5 - lp.y * 0.5);
    if uv.x <= 0.0 || uv.x >= 1.0 || uv.y <= 0.0 || uv.y >= 1.0 || lp.z >= 1.0 {
        return 1.0;
    }
    // Slope-scaled bias against acne.
    let cos_l = clamp(dot(n, g.sun.xyz), 0.05, 1.0);
    let bias = 0.0008 + 0.002 * sqrt(1.0 - cos_l * cos_l) / cos_l;
    let d = lp.z - bias;
    // One comparison sample: linear filtering gives 2×2 percentage-closer filtering.
    return textureSampleCompareLevel(shadow_map, shadow_sampler, uv, d);
}

@fragment
fn fs_main(i: VsOut) -> @location(0) vec4<f32> {
    // Back faces are culled, so the normal is always the seen side's.
    let n = normalize(i.normal);
    let albedo_rgb = textureSample(albedo, albedo_sampler, i.uv, i.layer).rgb * i.tint;
    let lambert = max(dot(n, g.sun.xyz), 0.0);
    var direct = 0.0;
    if lambert > 0.0 {
        direct = g.sun.w * lambert * sun_visibility(i.light, n) * cloud_transmission(i.ground);
    }
    // Without a fill light its intensity is 0 and this adds exactly nothing.
    let fill = g.fill.w * max(dot(n, g.fill.xyz), 0.0);
    let radiance = albedo_rgb * (g.light.x + fill + direct);
    return vec4<f32>(radiance * g.light.w, 1.0);
}

struct SkyOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) ndc: vec2<f32>,
};

@vertex
fn vs_sky(@builtin(vertex_index) vi: u32) -> SkyOut {
    // One triangle covering the screen, at the far plane.
    let p = vec2<f32>(f32((vi << 1u) & 2u), f32(vi & 2u)) * 2.0 - 1.0;
    var o: SkyOut;
    o.clip = vec4<f32>(p, 1.0, 1.0);
    o.ndc = p;
    return o;
}

@fragment
fn fs_sky(i: SkyOut) -> @location(0) vec4<f32> {
    let ray = normalize(g.cam_fwd.xyz + i.ndc.x * g.cam_right.w * g.cam_right.xyz
        - i.ndc.y * g.cam_down.w * g.cam_down.xyz);
    let up = ray.z;
    var c: vec3<f32>;
    if up >= 0.0 {
        c = mix(g.horizon.rgb, g.zenith.rgb, sqrt(up));
    } else {
        // Below the horizon beyond the world's ground: a dim haze.
        c = g.horizon.rgb * 0.6;
    }
    return vec4<f32>(c * g.light.y * g.light.w, 1.0);
}
