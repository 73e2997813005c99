// lighting.glsl: Blinn-Phong in eye space, shared by every fragment shader
// (pasted in by renderer.shader_source where a shader includes it).
// Colours from the colour map and the materials are sRGB; lighting is done
// on linear values (gamma 2.2) and the result encoded back to sRGB.
uniform vec3 light_dir_view;   // unit vector towards the (directional) light, eye space
uniform vec3 light_colour;
uniform float ambient;         // k_a
uniform float diffuse;         // k_d
uniform float specular;        // k_s
uniform float shininess;       // Blinn-Phong exponent

vec3 to_linear(vec3 c) { return pow(c, vec3(2.2)); }
vec3 to_srgb(vec3 c) { return pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)); }

// albedo: linear; N, V: unit, eye space (V from the surface towards the eye)
vec3 blinn_phong(vec3 albedo, vec3 N, vec3 V, float spec_scale) {
    vec3 L = light_dir_view;
    vec3 H = normalize(L + V);
    float nl = max(dot(N, L), 0.0);
    float nh = nl > 0.0 ? pow(max(dot(N, H), 0.0), shininess) : 0.0;
    return albedo * (ambient + diffuse * nl) * light_colour
         + spec_scale * specular * nh * light_colour;
}
