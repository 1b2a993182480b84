// The renderer's one shader module: lit instanced shapes, the fading ground with its grid,
// planar shadows on it, and rimmed markers. World frame, metres, Z up.

struct Globals {
    view_proj: mat4x4<f32>,
    // camera position (xyz)
    eye: vec4<f32>,
    // unit direction toward the key light (xyz), w: its strength
    key: vec4<f32>,
    // unit direction toward the fill light (xyz), w: its strength
    fill: vec4<f32>,
    // unit direction toward the light that casts the shadows (xyz; steeper than the key)
    shadow: vec4<f32>,
    // x: ground height (m), y: radius where the ground has faded into the backdrop (m),
    // zw: the ground's centre (m)
    ground: vec4<f32>,
    // ground albedo (rgb, linear), w: grid line spacing (m)
    ground_color: vec4<f32>,
    // backdrop colour (rgb, linear), w: shadow darkness in [0, 1]
    backdrop: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

struct VertexIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) stretch: f32,
};

// A rigid frame (rotation columns, translation), a per-axis scale (w: stretch length along
// local +Y for stretched vertices) and an RGBA colour (linear).
struct InstanceIn {
    @location(3) m0: vec4<f32>,
    @location(4) m1: vec4<f32>,
    @location(5) m2: vec4<f32>,
    @location(6) m3: vec4<f32>,
    @location(7) scale: vec4<f32>,
    @location(8) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

fn world_of(v: VertexIn, i: InstanceIn) -> vec3<f32> {
    let local = v.pos * i.scale.xyz + vec3<f32>(0.0, v.stretch * i.scale.w, 0.0);
    let model = mat4x4<f32>(i.m0, i.m1, i.m2, i.m3);
    return (model * vec4<f32>(local, 1.0)).xyz;
}

@vertex
fn vs_main(v: VertexIn, i: InstanceIn) -> VertexOut {
    var out: VertexOut;
    let world = world_of(v, i);
    let model = mat4x4<f32>(i.m0, i.m1, i.m2, i.m3);
    // a diagonal scale's inverse transpose is its inverse
    out.normal = normalize((model * vec4<f32>(v.normal / i.scale.xyz, 0.0)).xyz);
    out.world = world;
    out.color = i.color;
    out.clip = g.view_proj * vec4<f32>(world, 1.0);
    return out;
}

fn lit(albedo: vec3<f32>, n_in: vec3<f32>, world: vec3<f32>) -> vec3<f32> {
    let n = normalize(n_in);
    let view = normalize(g.eye.xyz - world);
    let key = max(dot(n, g.key.xyz), 0.0) * g.key.w;
    let fill = max(dot(n, g.fill.xyz), 0.0) * g.fill.w;
    // hemisphere ambient: brighter from the sky than from the ground
    let ambient = mix(0.16, 0.30, 0.5 + 0.5 * n.z);
    let half_v = normalize(g.key.xyz + view);
    let spec = pow(max(dot(n, half_v), 0.0), 48.0) * 0.18 * g.key.w;
    // a faint rim keeps silhouettes apart against the backdrop
    let rim = pow(1.0 - max(dot(n, view), 0.0), 3.0) * 0.08;
    return albedo * (ambient + key + fill) + vec3<f32>(spec + rim);
}

@fragment
fn fs_lit(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(lit(in.color.rgb, in.normal, in.world), in.color.a);
}

// Markers: lit, with a dark rim where the sphere turns away from the eye, so they read on
// any background.
@fragment
fn fs_marker(in: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let facing = dot(n, normalize(g.eye.xyz - in.world));
    let rim = smoothstep(0.42, 0.52, facing);
    let c = lit(in.color.rgb, n, in.world);
    return vec4<f32>(mix(vec3<f32>(0.02, 0.02, 0.03), c, rim), 1.0);
}

// The ground at `p` (on it), `shade` = 1 in the open and < 1 in shadow, faded into the backdrop
// with distance from the scene.
fn ground_at(p: vec3<f32>, shade: f32) -> vec4<f32> {
    let d = length(p.xy - g.ground.zw);
    let fade = smoothstep(0.35 * g.ground.y, g.ground.y, d);
    // anti-aliased grid lines
    let s = g.ground_color.w;
    let q = p.xy / s;
    let w = fwidth(q);
    let line = abs(fract(q - 0.5) - 0.5) / max(w, vec2<f32>(1e-6));
    let grid = 1.0 - min(min(line.x, line.y), 1.0);
    let base = g.ground_color.rgb * (0.55 + 0.45 * g.key.z * g.key.w) * (1.0 - 0.12 * grid);
    let c = base * shade;
    return vec4<f32>(mix(c, g.backdrop.rgb, fade), 1.0);
}

@fragment
fn fs_ground(in: VertexOut) -> @location(0) vec4<f32> {
    return ground_at(in.world, 1.0);
}

// Planar shadows: each vertex is pushed down the key light onto the ground.
@vertex
fn vs_shadow(v: VertexIn, i: InstanceIn) -> VertexOut {
    var out: VertexOut;
    let w = world_of(v, i);
    let l = g.shadow.xyz;
    let t = (w.z - g.ground.x) / max(l.z, 0.05);
    let p = vec3<f32>(w.x - l.x * t, w.y - l.y * t, g.ground.x);
    out.world = p;
    out.normal = vec3<f32>(0.0, 0.0, 1.0);
    out.color = i.color;
    out.clip = g.view_proj * vec4<f32>(p, 1.0);
    return out;
}

@fragment
fn fs_shadow(in: VertexOut) -> @location(0) vec4<f32> {
    return ground_at(in.world, 1.0 - g.backdrop.w);
}
