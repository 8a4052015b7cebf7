#version 330 core
// Flat: the polygon's intensity, in R = G = B.

flat in float v_intensity;

out vec4 frag_color;

void main()
{
    frag_color = vec4(v_intensity, v_intensity, v_intensity, 1.0);
}
