// The workbench's 3D scene: instanced frustums (bones, Pepper's torso, base and arms) and
// ellipsoids (joints, head, hands), lit by a head light. Instances carry their own geometry, so
// one small mesh per shape serves every figure.

struct Globals {
    view_proj: mat4x4<f32>,
    // xyz: camera position (world).
    eye: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

struct Instance {
    // Frustum: start point and its radius. Ellipsoid: centre (w unused).
    @location(1) a: vec4<f32>,
    // Frustum: end point and its radius. Ellipsoid: the three radii (w unused).
    @location(2) b: vec4<f32>,
    @location(3) color: vec4<f32>,
};

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

// Any unit vector perpendicular to `d`.
fn perpendicular(d: vec3<f32>) -> vec3<f32> {
    var other = vec3<f32>(0.0, 1.0, 0.0);
    if abs(d.y) > 0.9 {
        other = vec3<f32>(1.0, 0.0, 0.0);
    }
    return normalize(cross(d, other));
}

// Mesh vertex: (cos θ, sin θ, t along the axis, cap: 0 side, -1 start cap, +1 end cap).
@vertex
fn vs_frustum(@location(0) v: vec4<f32>, inst: Instance) -> Out {
    let axis = inst.b.xyz - inst.a.xyz;
    let len = max(length(axis), 1e-6);
    let d = axis / len;
    let u = perpendicular(d);
    let w = cross(d, u);
    let radial = u * v.x + w * v.y;
    let r = mix(inst.a.w, inst.b.w, v.z);
    let world = inst.a.xyz + axis * v.z + radial * r;
    var normal = normalize(radial * len + d * (inst.a.w - inst.b.w));
    if v.w != 0.0 {
        normal = d * v.w;
    }
    var out: Out;
    out.clip = globals.view_proj * vec4<f32>(world, 1.0);
    out.world = world;
    out.normal = normal;
    out.color = inst.color;
    return out;
}

// Mesh vertex: a point of the unit sphere (w unused).
@vertex
fn vs_ellipsoid(@location(0) v: vec4<f32>, inst: Instance) -> Out {
    let radii = max(inst.b.xyz, vec3<f32>(1e-6));
    let world = inst.a.xyz + v.xyz * radii;
    var out: Out;
    out.clip = globals.view_proj * vec4<f32>(world, 1.0);
    out.world = world;
    out.normal = normalize(v.xyz / radii);
    out.color = inst.color;
    return out;
}

@fragment
fn fs_main(in: Out) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let to_eye = normalize(globals.eye.xyz - in.world);
    // A head light a little above the camera, plus a soft sky term so nothing goes black.
    let light = normalize(to_eye + vec3<f32>(0.0, 0.6, 0.0));
    let diffuse = max(dot(n, light), 0.0);
    let sky = 0.5 + 0.5 * n.y;
    let h = normalize(light + to_eye);
    let specular = pow(max(dot(n, h), 0.0), 32.0) * 0.25;
    let shade = 0.28 + 0.55 * diffuse + 0.17 * sky;
    return vec4<f32>(in.color.rgb * shade + vec3<f32>(specular), in.color.a);
}
