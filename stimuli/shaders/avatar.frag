#version 330 core
// Base colour (factor x texture, linear) times the vertex light; display gamma.

in vec3 v_light;
in vec2 v_uv;

uniform vec4 base_color;
uniform bool textured;
uniform sampler2D base_texture;   // sRGB texels, decoded to linear here

out vec4 color;

void main() {
    vec3 c = base_color.rgb;
    if (textured) {
        c *= pow(texture(base_texture, v_uv).rgb, vec3(2.2));
    }
    color = vec4(pow(clamp(c * v_light, 0.0, 1.0), vec3(0.454545)), 1.0);
}
