#version 330 core
// A user's avatar: positions already posed and in world space (metres), lit per fragment.

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 uv;

uniform mat4 view_projection;

out vec3 v_normal;
out vec2 v_uv;

void main() {
    v_normal = normal;
    v_uv = uv;
    gl_Position = view_projection * vec4(position, 1.0);
}
