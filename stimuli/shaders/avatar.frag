#version 330 core
// Base colour (factor x texture, linear) under the key, fill and rim lights; display gamma.

in vec3 v_normal;
in vec2 v_uv;

uniform vec4 base_color;
uniform bool textured;
uniform sampler2D base_texture;   // sRGB texels, decoded to linear here
uniform vec3 ambient;
uniform vec3 light_dir[3];
uniform vec3 light_color[3];

out vec4 color;

void main() {
    vec4 c = base_color;
    if (textured) {
        vec4 t = texture(base_texture, v_uv);
        c *= vec4(pow(t.rgb, vec3(2.2)), t.a);
    }
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    vec3 lit = ambient * c.rgb;
    for (int i = 0; i < 3; i++) {
        lit += light_color[i] * c.rgb * max(dot(n, light_dir[i]), 0.0) * 0.318310;
    }
    color = vec4(pow(clamp(lit, 0.0, 1.0), vec3(0.454545)), 1.0);
}
