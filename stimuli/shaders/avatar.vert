#version 330 core
// A user's avatar: positions already posed and in world space (metres). Diffuse light per
// vertex, as for our head: on a CPU rasterizer (llvmpipe) per-fragment lighting is most of a
// frame, and avatars are tessellated finely enough.

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 uv;

uniform mat4 view_projection;
uniform vec3 ambient;
uniform vec3 light_dir[3];       // unit vectors towards the lights: key, fill, rim
uniform vec3 light_color[3];     // colour x intensity

out vec3 v_light;                // irradiance / pi
out vec2 v_uv;

void main() {
    vec3 lit = ambient;
    for (int i = 0; i < 3; i++) {
        lit += light_color[i] * max(dot(normal, light_dir[i]), 0.0) * 0.318310;
    }
    v_light = lit;
    v_uv = uv;
    gl_Position = view_projection * vec4(position, 1.0);
}
