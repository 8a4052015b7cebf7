#version 330 core
// Blinn-Phong written by hand, per pixel:
//     I = Ia*Ka + sum_i Ip_i * ( Kd*(N.L_i) + Ks*(N.H_i)^n ),  H_i = normalize(L_i + V)
// Its CPU twin is Blinn in blinn.py; the vertex stage is the built-in phong.vert.
// The scene needs at least one light (an array of NUM_LIGHTS = 0 does not compile).

uniform vec3 u_eye;
uniform vec3 u_light_position[NUM_LIGHTS];
uniform vec3 u_light_ip[NUM_LIGHTS];
uniform vec3 u_Ia;
uniform vec3 u_Ka;
uniform vec3 u_Kd;
uniform vec3 u_Ks;
uniform float u_n;

INTERP in vec3 v_position;
INTERP in vec3 v_normal;

out vec4 frag_color;

void main()
{
    vec3 N = normalize(v_normal);  // interpolation shortens the normal
    vec3 V = normalize(u_eye - v_position);
    vec3 I = u_Ia * u_Ka;
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 L = normalize(u_light_position[i] - v_position);
        float NdotL = dot(N, L);
        if (NdotL <= 0.0)
            continue;  // the light is behind the surface: no diffuse, no specular
        vec3 H = normalize(L + V);
        float NdotH = max(dot(N, H), 0.0);
        float specular = NdotH > 0.0 ? pow(NdotH, u_n) : 0.0;  // pow(0, n) is undefined in GLSL
        I += u_light_ip[i] * (u_Kd * NdotL + u_Ks * specular);
    }
    frag_color = vec4(I, 1.0);
}
