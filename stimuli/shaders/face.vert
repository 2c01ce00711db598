#version 330 core
// Diffuse light is computed here, per vertex: the head is finely tessellated and smooth, and
// on a CPU rasterizer (llvmpipe) per-fragment lighting of three lights is most of a frame.

layout(location = 0) in vec3 position;   // metres, head space
layout(location = 1) in vec3 normal;

uniform mat4 view_projection;
uniform vec3 eye;                // camera position, metres
uniform vec3 base_color;         // linear RGB
uniform vec3 ambient;
uniform vec3 light_dir[3];       // unit vectors towards the lights: key, fill, rim
uniform vec3 light_color[3];     // colour x intensity
uniform vec3 depth_shade;        // (z of full shade, z of no shade, light left at full shade)

out vec3 v_normal;
out vec3 v_half;                 // key light's half vector
out vec3 v_diffuse;              // linear RGB
out float v_shade;

void main() {
    // Inside the mouth less light arrives the further back a surface is: a cheap stand-in for
    // occlusion, so the tongue and teeth read against the dark cavity.
    float shade = mix(depth_shade.z, 1.0, smoothstep(depth_shade.x, depth_shade.y, position.z));
    vec3 c = ambient * base_color;
    for (int i = 0; i < 3; i++) {
        c += light_color[i] * base_color * max(dot(normal, light_dir[i]), 0.0) * 0.318310;
    }
    v_diffuse = c * shade;
    v_shade = shade;
    v_normal = normal;
    v_half = normalize(light_dir[0] + normalize(eye - position));
    gl_Position = view_projection * vec4(position, 1.0);
}
