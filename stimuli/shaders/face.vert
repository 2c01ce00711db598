#version 330 core
// Diffuse light per vertex: the head is finely tessellated and smooth, and on a CPU rasterizer
// (llvmpipe) per-fragment lighting is most of a frame. Matte materials (skin, hair: broad
// highlights) get their specular and display gamma here too, glossy ones per fragment.

layout(location = 0) in vec3 position;   // metres, head space
layout(location = 1) in vec3 normal;

uniform mat4 view_projection;
uniform mat4 model;              // the part's node: the head's turn, an eye's gaze
uniform mat3 normal_model;       // its rotation
uniform vec3 eye;                // camera position, metres
uniform vec3 base_color;         // linear RGB
uniform vec3 ambient;
uniform vec3 light_dir[3];       // unit vectors towards the lights: key, fill, rim
uniform vec3 light_color[3];     // colour x intensity
uniform vec3 depth_shade;        // (z of full shade, z of no shade, light left at full shade)
uniform bool matte;
uniform float shininess;         // Blinn-Phong exponent from the material's roughness
uniform float specular;          // its normalised strength

out vec3 v_normal;
out vec3 v_half;                 // key light's half vector
out vec3 v_color;                // matte: display RGB; glossy: linear diffuse
out float v_shade;

void main() {
    // Inside the mouth less light arrives the further back a surface is: a cheap stand-in for
    // occlusion, so the tongue and teeth read against the dark cavity.
    // (in head space: the mouth's depth does not change when the head turns)
    float shade = mix(depth_shade.z, 1.0, smoothstep(depth_shade.x, depth_shade.y, position.z));
    vec3 world = (model * vec4(position, 1.0)).xyz;
    vec3 n = normal_model * normal;
    vec3 c = ambient * base_color;
    for (int i = 0; i < 3; i++) {
        c += light_color[i] * base_color * max(dot(n, light_dir[i]), 0.0) * 0.318310;
    }
    c *= shade;
    vec3 h = normalize(light_dir[0] + normalize(eye - world));
    if (matte) {
        float ndl = max(dot(n, light_dir[0]), 0.0);
        c += light_color[0] * specular * pow(max(dot(n, h), 0.0), shininess) * ndl * shade;
        c = pow(clamp(c, 0.0, 1.0), vec3(0.454545));
    }
    v_color = c;
    v_shade = shade;
    v_normal = n;
    v_half = h;
    gl_Position = view_projection * vec4(world, 1.0);
}
