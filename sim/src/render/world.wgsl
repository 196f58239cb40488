// World passes: sun shadow map (depth only), sky, and lit textured geometry.
// Radiance model (linear): albedo * tint * (ambient + sun * max(n·l, 0) * shadow * cloud).

struct Globals {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    // xyz: unit vector towards the sun; w: sun intensity.
    sun: vec4<f32>,
    // x: ambient intensity, y: sky intensity, z: shadow-map texel (uv units), w: sub-frame weight.
    light: vec4<f32>,
    // x: cloud threshold (1 - cover mapped to noise), y: 1/scale_m, z: darkness, w: 1 if clouds.
    cloud: vec4<f32>,
    // xy: drift offset, metres; zw: seed offset.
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

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) tint: vec3<f32>,
    @location(4) layer: u32,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) tint: vec3<f32>,
    @location(4) @interpolate(flat) layer: u32,
};

@vertex
fn vs_shadow(v: VsIn) -> @builtin(position) vec4<f32> {
    let world = m.world_from_model * vec4<f32>(v.position, 1.0);
    return g.light_view_proj * world;
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    var o: VsOut;
    let world = m.world_from_model * vec4<f32>(v.position, 1.0);
    o.clip = g.view_proj * world;
    o.world = world.xyz;
    o.normal = (m.world_from_model * vec4<f32>(v.normal, 0.0)).xyz;
    o.uv = v.uv;
    o.tint = v.tint;
    o.layer = v.layer;
    return o;
}

fn hash2(p: vec2<f32>) -> f32 {
    let q = fract(p * vec2<f32>(0.1031, 0.1030));
    let r = q + dot(q, q.yx + 33.33);
    return fract((r.x + r.y) * r.x);
}

fn value_noise(p: vec2<f32>) -> f32 {
    let i = floor(p);
    let f = fract(p);
    let s = f * f * (3.0 - 2.0 * f);
    let a = hash2(i);
    let b = hash2(i + vec2<f32>(1.0, 0.0));
    let c = hash2(i + vec2<f32>(0.0, 1.0));
    let d = hash2(i + vec2<f32>(1.0, 1.0));
    return mix(mix(a, b, s.x), mix(c, d, s.x), s.y);
}

// Fraction of the sun that reaches a point through the clouds.
fn cloud_transmission(world: vec3<f32>) -> f32 {
    if g.cloud.w < 0.5 {
        return 1.0;
    }
    // Cloud shadows are cast along the sun ray onto the ground plane.
    let p = (world.xy - g.cloud_offset.xy) * g.cloud.y + g.cloud_offset.zw;
    let n = 0.5 * value_noise(p) + 0.3 * value_noise(p * 2.03 + 17.0) + 0.2 * value_noise(p * 4.01 + 41.0);
    let covered = smoothstep(g.cloud.x - 0.04, g.cloud.x + 0.04, n);
    return 1.0 - g.cloud.z * covered;
}

fn sun_visibility(world: vec3<f32>, n: vec3<f32>) -> f32 {
    let lp = g.light_view_proj * vec4<f32>(world, 1.0);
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
fn fs_main(i: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var n = normalize(i.normal);
    if !front {
        // Billboards are double-sided: light the side that is seen.
        n = -n;
    }
    let albedo_rgb = textureSample(albedo, albedo_sampler, i.uv, i.layer).rgb * i.tint;
    let lambert = max(dot(n, g.sun.xyz), 0.0);
    var direct = 0.0;
    if lambert > 0.0 {
        direct = g.sun.w * lambert * sun_visibility(i.world, n) * cloud_transmission(i.world);
    }
    let radiance = albedo_rgb * (g.light.x + direct);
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
