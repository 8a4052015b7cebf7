#version 330 core
// Gouraud: the interpolated vertex intensity, in R = G = B.

INTERP in float v_intensity;

out vec4 frag_color;

void main()
{
    frag_color = vec4(v_intensity, v_intensity, v_intensity, 1.0);
}
