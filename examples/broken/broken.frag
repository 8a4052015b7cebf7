#version 330 core
// A Phong fragment shader with a bug: the interpolated normal is used as it is,
// without making it unit again.  Interpolation shortens normals, so the light
// is too dark inside each polygon and right at its corners.  The CPU twin
// (broken.py) renormalizes, as phong.frag does: check shows where they part.
#include "lighting.glsl"

INTERP in vec3 v_position;
INTERP in vec3 v_normal;

out vec4 frag_color;

void main()
{
    vec3 I = intensity(v_position, v_normal);  // BUG: interpolated_normal(v_normal)
    frag_color = vec4(I, 1.0);
}
