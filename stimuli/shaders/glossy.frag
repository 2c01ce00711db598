#version 330 core
// Glossy materials (lips, teeth, tongue, eyes): the key light's highlight per fragment, on top
// of the interpolated diffuse light, then the display gamma.

in vec3 v_normal;
in vec3 v_half;
in vec3 v_color;
in float v_shade;

uniform float shininess;
uniform float specular;
uniform vec3 key_dir;
uniform vec3 key_color;

out vec4 frag_color;

void main() {
    vec3 n = normalize(v_normal);
    float ndl = max(dot(n, key_dir), 0.0);
    float s = specular * pow(max(dot(n, normalize(v_half)), 0.0), shininess) * ndl * v_shade;
    frag_color = vec4(pow(clamp(v_color + key_color * s, 0.0, 1.0), vec3(0.454545)), 1.0);
}
