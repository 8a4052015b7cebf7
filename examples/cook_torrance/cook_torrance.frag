#version 330 core
// Cook-Torrance per pixel, Beckmann distribution, Schlick's Fresnel, the V-cavity G:
//     I = Ia*Ka + sum_i Ip_i * (N.L_i) * ( Kd + Ks * D F G / (4 (N.L_i) (N.V)) )
//     D = exp(-(1 - c^2) / (m^2 c^2)) / (pi m^2 c^4),  c = N.H_i,  m = u_roughness
// Its CPU twin is CookTorrance in cook_torrance.py (which declares its float32 bound);
// the vertex stage is the built-in phong.vert.  The scene needs at least one light.

uniform vec3 u_eye;
uniform vec3 u_light_position[NUM_LIGHTS];
uniform vec3 u_light_ip[NUM_LIGHTS];
uniform vec3 u_Ia;
uniform vec3 u_Ka;
uniform vec3 u_Kd;
uniform vec3 u_Ks;
uniform float u_roughness;
uniform float u_f0;

INTERP in vec3 v_position;
INTERP in vec3 v_normal;

out vec4 frag_color;

const float PI = 3.14159265358979;

void main()
{
    vec3 N = normalize(v_normal);  // interpolation shortens the normal
    vec3 V = normalize(u_eye - v_position);
    float NdotV = max(dot(N, V), 1e-4);
    float m2 = u_roughness * u_roughness;
    vec3 I = u_Ia * u_Ka;
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 L = normalize(u_light_position[i] - v_position);
        float NdotL = dot(N, L);
        if (NdotL <= 0.0)
            continue;  // the light is behind the surface
        vec3 H = normalize(L + V);
        float c = max(dot(N, H), 1e-4);
        float VdotH = max(dot(V, H), 1e-4);
        float c2 = c * c;
        float D = exp((c2 - 1.0) / (m2 * c2)) / (PI * m2 * c2 * c2);
        float x = max(1.0 - VdotH, 0.0);  // Schlick's (1 - V.H)^5, products: pow(0, y) is undefined
        float F = u_f0 + (1.0 - u_f0) * (x * x * x * x * x);
        float G = min(1.0, min(2.0 * c * NdotV / VdotH, 2.0 * c * NdotL / VdotH));
        float specular = D * F * G / (4.0 * NdotV);  // times N.L / N.L
        I += u_light_ip[i] * (u_Kd * NdotL + u_Ks * specular);
    }
    frag_color = vec4(I, 1.0);
}
