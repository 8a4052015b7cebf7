#version 330 core
// Phong: the reflection model per pixel, at the interpolated position and normal.
#include "lighting.glsl"

INTERP in vec3 v_position;
INTERP in vec3 v_normal;

out vec4 frag_color;

void main()
{
#ifdef AMBIENT_ONLY
    vec3 N = vec3(0.0);  // no light term: the normal is not read
#else
    vec3 N = interpolated_normal(v_normal);  // interpolation shortens normals; vec3(0) if they cancel
#endif
    vec3 I = intensity(v_position, N);
    frag_color = vec4(I, 1.0);
}
