// The scene's fragments: colour, class and planar depth in one pass (scenarios/render/gl).
// Defined by the program (scenarios/render/gl/programs.py): the classes GROUND, ROAD, EGO,
// STATIC, TARGET_SLOT and GROUND_Z (scenarios/core/drawing.py), and the features SHADOWS,
// CONDITION, FOG, WET, LAMPS, SATURATION, HEADLIGHTS the program is compiled with.
uniform vec3 sun;
uniform vec4 target;       // centre x, y, half length (x), half width (y)
uniform float ambient;
uniform float diffuse;
#ifdef CONDITION
uniform vec3 sun_rgb;       // the sun's colour x its strength (scenarios.core.conditions)
uniform vec3 amb_rgb;       // the ambient light's colour x its strength
uniform vec3 sky_rgb;       // what wet ground reflects at grazing angles
uniform vec3 eye;           // the camera's position (world), for highlights
uniform float fog;          // extinction per metre
uniform vec3 fog_rgb;
uniform float wet;          // 0 dry .. 1 wet ground
uniform float geo_unshade;  // 1 / SHADOW_FACTOR: the streetlights' geometry shadows undone
#ifdef LAMPS
uniform sampler2D lamp_map; // the streetlights' summed light vector on the ground (world xy)
uniform vec4 lamp_box;      // the map's corner (x, y) and 1 / its size (x, y)
uniform vec3 lamp_rgb;
#endif
#ifdef HEADLIGHTS
uniform vec4 light_pos[2];  // the ego's headlights, reversing lights: xyz, strength
uniform vec4 light_dir[2];  // the beam's axis, the cosine where it ends
uniform vec4 light_rgb[2];  // colour, the cosine where it is full
#endif
#endif
#ifdef SHADOWS
uniform mat4 light_static;  // world -> static shadow map [0,1]^3
uniform mat4 light_ego;     // world -> ego shadow map [0,1]^3
uniform sampler2DShadow shadow_static;
uniform sampler2DShadow shadow_ego;
uniform vec3 ego_xyr;       // ego centre and the radius its shadow can reach
#endif
in vec3 v_world;
in vec3 v_nrm;
in vec3 v_col;
flat in vec2 v_mat;
in float v_z;
layout(location = 0) out vec3 out_rgb;
layout(location = 1) out float out_class;
layout(location = 2) out float out_depth;

#ifdef SHADOWS
float lit_by(sampler2DShadow map, mat4 m, float bias) {
    vec4 p = m * vec4(v_world, 1.0);
    if (p.x <= 0.0 || p.x >= 1.0 || p.y <= 0.0 || p.y >= 1.0 || p.z >= 1.0) return 1.0;
    return texture(map, vec3(p.xy, p.z - bias));
}
#endif

#ifdef CONDITION
#ifdef WET
float tri(float x) { return abs(fract(x) - 0.5) * 4.0 - 1.0; }  // a cheap wave in [-1, 1]

float puddle(vec2 p) {
    // crossed triangle waves, stable in world space: patches of standing water
    float n = tri(p.x * 0.097 + tri(p.y * 0.059) * 0.35)
        * tri(p.y * 0.083 + tri(p.x * 0.047) * 0.3);
    return smoothstep(0.35, 0.7, n);
}

float pow64(float x) {
    x *= x; x *= x; x *= x; x *= x; x *= x; return x * x;
}
#endif

#ifdef HEADLIGHTS
// One of the ego's beams (i = 0 headlights, 1 reversing lights): an analytic spot, no map.
vec3 beam(int i, vec3 n, float self_lit, inout vec3 spec, vec3 v, float gloss) {
    vec3 L = light_pos[i].xyz - v_world;
    float d2 = dot(L, L);
    vec3 l = L * inversesqrt(d2);
    float cone = smoothstep(light_dir[i].w, light_rgb[i].w, dot(-l, light_dir[i].xyz)) * self_lit;
    float e;
    if (i == 0) {
        // a low beam: its intensity grows towards the cut-off just below the horizon as
        // 1 / (sin^3 + c) of the angle down, so the asphalt is lit evenly out to ~10 m and
        // fades beyond; nothing above the cut-off, nothing steeply under the bumper
        float lz = l.z;
        e = light_pos[i].w * cone * smoothstep(0.45, 0.2, lz) * smoothstep(-0.03, 0.01, lz)
            / ((lz * lz * lz + 2.2e-4) * d2);
    } else {
        e = light_pos[i].w * cone / (d2 + 1.0);
    }
#ifdef WET
    spec += light_rgb[i].rgb * (e * gloss * 3.0 * pow64(max(dot(n, normalize(l + v)), 0.0)));
#endif
    return light_rgb[i].rgb * (e * max(dot(n, l), 0.0));
}
#endif

vec3 shade(vec3 albedo, float d, int cls) {
    vec3 n = normalize(v_nrm);
    vec3 light = amb_rgb + sun_rgb * d;
    vec3 v = vec3(0.0);
    float gloss = 0.0;
    vec3 spec = vec3(0.0);
#ifdef WET
    v = normalize(eye - v_world);
    if (v_world.z < GROUND_Z && n.z > 0.9) {  // the ground is wet: darker, glossy, puddles
        float pud = puddle(v_world.xy) * wet;
        albedo *= mix(1.0, 0.5, wet) * (1.0 - 0.35 * pud);
        gloss = wet * (0.35 + 0.65 * pud);
    }
#endif
    vec3 lamps = vec3(0.0);
#ifdef LAMPS
    // the streetlights: their light vector at the ground, baked once per world
    if (cls == STATIC && v_world.z > 11.5) return lamp_rgb * 1.6;  // a lamp head glows
    vec3 s = texture(lamp_map, (v_world.xy - lamp_box.xy) * lamp_box.zw).xyz;
    lamps += lamp_rgb * max(dot(n, s), 0.0);
#endif
#ifdef HEADLIGHTS
    float self_lit = cls == EGO ? 0.0 : 1.0;  // the ego's lights do not light the ego
    lamps += beam(0, n, self_lit, spec, v, gloss) + beam(1, n, self_lit, spec, v, gloss);
#endif
    // the lights saturate softly instead of clipping to white near the lamps
    light += lamps / (1.0 + lamps * (1.0 / 1.5));
    vec3 c = albedo * light;
#ifdef WET
    if (gloss > 0.0) {
        float f = 1.0 - max(dot(n, v), 0.0);
        f *= f;
        c += spec / (1.0 + spec * (1.0 / 1.2)) + sky_rgb * (gloss * 0.45 * f * f);
    }
#endif
#ifdef FOG
    c = mix(c, fog_rgb, 1.0 - exp(-fog * v_z));
#endif
    return c;
}
#endif

void main() {
    float cls = v_mat.x;
    if ((cls == float(GROUND) || cls == float(ROAD)) && v_world.z < GROUND_Z
        && abs(v_world.x - target.x) <= target.z && abs(v_world.y - target.y) <= target.w)
        cls = float(TARGET_SLOT);
    float d = max(dot(normalize(v_nrm), sun), 0.0);
#ifdef CONDITION
    bool geo = v_mat.y < 0.5;  // a streetlight's geometry shadow: drawn as the asphalt
#endif
#ifdef SHADOWS
#ifdef CONDITION
    if (d > 0.0) {
#else
    if (v_mat.y > 0.5 && d > 0.0) {
#endif
        float slope = 1.0 - d;
        float lit = lit_by(shadow_static, light_static, 0.0008 + 0.002 * slope);
        vec2 e = v_world.xy - ego_xyr.xy;
        if (dot(e, e) < ego_xyr.z * ego_xyr.z)
            lit = min(lit, lit_by(shadow_ego, light_ego, 0.002 + 0.004 * slope));
        d *= lit;
    }
#endif
#ifdef CONDITION
    out_rgb = shade(geo ? v_col * geo_unshade : v_col, d, int(cls + 0.5));
#else
    out_rgb = v_col * (ambient + diffuse * d);
#endif
    out_class = cls / 255.0;
    out_depth = v_z;
}
