#version 330
// sphere.frag: a sphere obstacle (particles outside) or container (inside),
// lit per fragment with the exact normal (P - centre) / r. A container shows
// only its far, inner wall (its front faces are discarded) so it never hides
// the particles inside; faint latitude/longitude lines show its shape.
#include "lighting.glsl"
uniform mat4 view;
uniform vec3 offset;          // centre
uniform bool inside;
uniform vec3 albedo;
in vec3 v_world;
in vec3 v_eye;
out vec4 frag;

void main() {
    if (inside == gl_FrontFacing) discard;
    vec3 n = normalize(v_world - offset);
    if (inside) n = -n;
    vec3 N = normalize(mat3(view) * n);
    vec3 V = normalize(-v_eye);
    // Grid lines every 15 degrees, filtered by fwidth.
    vec3 u = normalize(v_world - offset);
    vec2 ll = vec2(atan(u.y, u.x), asin(clamp(u.z, -1.0, 1.0))) * (12.0 / 3.14159265);
    vec2 g = abs(fract(ll - 0.5) - 0.5) / max(fwidth(ll), vec2(1e-4));
    float line = 1.0 - clamp(min(g.x, g.y), 0.0, 1.0);
    vec3 base = mix(albedo, albedo * 0.75, 0.6 * line);
    frag = vec4(to_srgb(blinn_phong(to_linear(base), N, V, 1.0)), 1.0);
}
