#version 330 core
// Oren-Nayar: world position and normal passed on (found by its name, next to oren_nayar.py).

uniform mat4 u_model;
uniform mat3 u_normal_matrix;
uniform mat4 u_view_projection;

in vec3 in_position;
in vec3 in_normal;

INTERP out vec3 v_position;
INTERP out vec3 v_normal;

void main()
{
    vec4 world = u_model * vec4(in_position, 1.0);
    v_position = world.xyz;
    v_normal = normalize(u_normal_matrix * in_normal);
    gl_Position = u_view_projection * world;
}
