// The sensor: lens remap, pixel-area integration, vignetting, exposure gain, read +
// shot noise, 8-bit clipping. The output target is sRGB-encoded (the webcam's transfer
// curve), so the hardware applies the gamma on write.
//
// `fs_lensmap` runs once per camera: for every sub-sample of every output pixel it
// inverts the lens model (Newton on the Brown–Conrady radius, or the equidistant
// fisheye) and stores where that ray lands in the perspective render, plus the
// vignetting there. `fs_sensor` runs per frame and only looks the map up.

// Sub-samples per pixel along each axis (pipeline-overridable, so loops unroll).
override SS: u32 = 1u;

struct Sensor {
    // x, y: output size; z, w: render-target size (pixels).
    size: vec4<f32>,
    // x: lens kind (0 pinhole, 1 Brown–Conrady, 2 fisheye), y: k1, z: k2, w: output focal px.
    lens: vec4<f32>,
    // x: render focal px, y: supersample, z: gain, w: vignetting.
    render: vec4<f32>,
    // x: read noise, y: shot noise (fractions of full scale at the sensor), z: analog gain.
    noise: vec4<f32>,
    // x: the frame's noise seed, already hashed on the CPU (`pcg(seed.x ^ pcg(seed.y))`:
    // the same for every pixel, so not worth hashing 76,800 times).
    seed: vec4<u32>,
};

@group(0) @binding(0) var<uniform> s: Sensor;
@group(0) @binding(1) var hdr: texture_2d<f32>;
@group(0) @binding(2) var hdr_sampler: sampler;
@group(0) @binding(3) var lens_map: texture_2d<f32>;

@vertex
fn vs_full(@builtin(vertex_index) vi: u32) -> @builtin(position) vec4<f32> {
    let p = vec2<f32>(f32((vi << 1u) & 2u), f32(vi & 2u)) * 2.0 - 1.0;
    return vec4<f32>(p, 0.0, 1.0);
}

fn undistort(d: vec2<f32>) -> vec2<f32> {
    let kind = s.lens.x;
    let rd = length(d);
    if kind < 0.5 || rd < 1e-7 {
        return d;
    }
    if kind < 1.5 {
        // Newton on ru (1 + k1 ru² + k2 ru⁴) = rd.
        var ru = rd;
        for (var k = 0; k < 8; k = k + 1) {
            let r2 = ru * ru;
            let f = ru * (1.0 + s.lens.y * r2 + s.lens.z * r2 * r2) - rd;
            let df = 1.0 + 3.0 * s.lens.y * r2 + 5.0 * s.lens.z * r2 * r2;
            ru = ru - f / df;
        }
        return d * (ru / rd);
    }
    // Equidistant fisheye: rd is the angle off the axis.
    return d * (tan(rd) / rd);
}

// Drawn over a (width·SS) × (height·SS) target: one texel per sub-sample. The target
// is 16-bit float (the one float format every backend renders to), so the render-target
// pixel coordinate is split into an integer part (exact below 2048) and a fraction.
@fragment
fn fs_lensmap(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let sub = frag.xy / f32(SS);
    let c_out = s.size.xy * 0.5;
    let d = (sub - c_out) / s.lens.w;
    let u = undistort(d);
    let p = s.size.zw * 0.5 + u * s.render.x;
    let whole = floor(p);
    return vec4<f32>(whole, p - whole);
}

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// A unit normal variate from one hash: the sum of four 8-bit uniforms (Irwin–Hall),
// centred and scaled; cheap and close to Gaussian within ±3σ.
fn gauss(h: u32) -> f32 {
    let b = vec4<f32>(f32(h & 255u), f32((h >> 8u) & 255u), f32((h >> 16u) & 255u), f32(h >> 24u));
    return ((b.x + b.y + b.z + b.w + 2.0) / 256.0 - 2.0) * 1.7320508;
}

@fragment
fn fs_sensor(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let pixel = vec2<i32>(floor(frag.xy));
    var sum = vec3<f32>(0.0);
    for (var b = 0u; b < SS; b = b + 1u) {
        for (var a = 0u; a < SS; a = a + 1u) {
            let m = textureLoad(lens_map, pixel * i32(SS) + vec2<i32>(i32(a), i32(b)), 0);
            let p = (m.xy + m.zw) / s.size.zw;
            sum = sum + textureSampleLevel(hdr, hdr_sampler, p, 0.0).rgb;
        }
    }
    // Vignetting 1 - v r², r = 1 at the image corner.
    let c_out = s.size.xy * 0.5;
    let r = length((frag.xy - c_out) / c_out) * 0.70710678;
    var lin = sum * (s.render.z * (1.0 - s.render.w * r * r) / f32(SS * SS));
    // Sensor noise per channel: read noise plus shot noise growing with sqrt(signal),
    // both at the sensor, before the analog gain `a` (noise.z, ≥ 1), which amplifies
    // them with the signal: with the sensor signal e = lin / a,
    // sigma_out = a sqrt(r² + k² e) = sqrt(a² r² + a k² lin). So a dark scene brightened
    // by gain stays noisy, and its contrast fades into the noise (paper §V-B, dusk).
    // Always computed (sigma is 0 for a noiseless camera, which adds exactly 0): on
    // llvmpipe a branch around this costs more than the noise itself, taken or not.
    let base = pcg(u32(pixel.x) + pcg(u32(pixel.y) + s.seed.x));
    let a = s.noise.z;
    let sigma = sqrt(a * a * (s.noise.x * s.noise.x) + a * (s.noise.y * s.noise.y * max(lin, vec3<f32>(0.0))));
    let n = vec3<f32>(gauss(base), gauss(pcg(base ^ 0x68e31da4u)), gauss(pcg(base ^ 0xb5297a4du)));
    lin = lin + sigma * n;
    // Limited dynamic range: clip, then the target's sRGB encoding and 8-bit rounding.
    return vec4<f32>(clamp(lin, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}
