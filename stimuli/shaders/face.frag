#version 330 core
// The key light's specular highlight, per fragment (it is what shows the lips' and the
// tongue's shape), on top of the interpolated diffuse light; then the display gamma.

in vec3 v_normal;
in vec3 v_half;
in vec3 v_diffuse;
in float v_shade;

uniform float shininess;         // Blinn-Phong exponent from the material's roughness
uniform float specular;          // its normalised strength (F0 x (n + 8) / 8 pi)
uniform vec3 key_dir;
uniform vec3 key_color;

out vec4 frag_color;

void main() {
    vec3 n = normalize(v_normal);
    float ndl = max(dot(n, key_dir), 0.0);
    float s = specular * pow(max(dot(n, normalize(v_half)), 0.0), shininess) * ndl * v_shade;
    vec3 c = v_diffuse + key_color * s;
    frag_color = vec4(pow(clamp(c, 0.0, 1.0), vec3(0.454545)), 1.0);
}
