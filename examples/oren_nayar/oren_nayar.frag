#version 330 core
// Oren-Nayar diffuse reflection (the qualitative model, Oren & Nayar 1994), no specular:
//     I = Ia*Ka + sum_i Ip_i * Kd * (N.L_i) * (A + B * max(0, cos(phi_i - phi_r)) * sin(alpha) * tan(beta))
// with A = 1 - 0.5 s^2/(s^2 + 0.33), B = 0.45 s^2/(s^2 + 0.09), s = u_roughness (radians),
// computed without angles: cos(phi_i - phi_r) sin(alpha) tan(beta) = s' / max(N.L, N.V),
// s' = L.V - (N.L)(N.V) (Fujii's form; it has no acos and no division by a vanishing sine).
// Its CPU twin is OrenNayar in oren_nayar.py.

uniform vec3 u_eye;
uniform vec3 u_light_position[NUM_LIGHTS];
uniform vec3 u_light_ip[NUM_LIGHTS];
uniform vec3 u_Ia;
uniform vec3 u_Ka;
uniform vec3 u_Kd;

uniform float u_roughness;  // sigma, radians; 0 is Lambert

INTERP in vec3 v_position;
INTERP in vec3 v_normal;

out vec4 frag_color;

void main()
{
    float s2 = u_roughness * u_roughness;
    float A = 1.0 - 0.5 * s2 / (s2 + 0.33);
    float B = 0.45 * s2 / (s2 + 0.09);
    vec3 N = normalize(v_normal);
    vec3 V = normalize(u_eye - v_position);
    float NdotV = dot(N, V);
    vec3 I = u_Ia * u_Ka;
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 L = normalize(u_light_position[i] - v_position);
        float NdotL = dot(N, L);
        if (NdotL <= 0.0)
            continue;
        float s = dot(L, V) - NdotL * NdotV;
        float t = max(NdotL, NdotV);  // >= N.L > 0
        I += u_light_ip[i] * u_Kd * NdotL * (A + B * max(s, 0.0) / t);
    }
    frag_color = vec4(I, 1.0);
}
