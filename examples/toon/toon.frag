#version 330 core
// Toon (cel) shading: the diffuse term in u_bands flat bands and one specular
// spot, with edges u_softness wide (smoothstep) so that they stay
// anti-aliased and a float32 rounding cannot flip a pixel from band to band.
// Its CPU twin is Toon in toon.py; the vertex stage is the built-in phong.vert.

uniform vec3 u_eye;
uniform vec3 u_light_position[NUM_LIGHTS];
uniform vec3 u_light_ip[NUM_LIGHTS];
uniform vec3 u_Ia;
uniform vec3 u_Ka;
uniform vec3 u_Kd;
uniform vec3 u_Ks;

uniform float u_bands;  // number of diffuse bands
uniform float u_softness;  // width of a band edge, as a fraction of a band
uniform float u_highlight;  // N.H above which the specular spot is lit

INTERP in vec3 v_position;
INTERP in vec3 v_normal;

out vec4 frag_color;

// N.L quantized to u_bands levels; each step a smoothstep u_softness wide, centred between levels.
float bands(float x)
{
    float t = x * u_bands;
    float k = floor(t);
    return (k + smoothstep(0.5 - 0.5 * u_softness, 0.5 + 0.5 * u_softness, t - k)) / u_bands;
}

void main()
{
    vec3 N = normalize(v_normal);
    vec3 V = normalize(u_eye - v_position);
    vec3 I = u_Ia * u_Ka;
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 L = normalize(u_light_position[i] - v_position);
        float NdotL = dot(N, L);
        if (NdotL <= 0.0)
            continue;
        vec3 H = normalize(L + V);
        float spot = smoothstep(u_highlight - 0.5 * u_softness * (1.0 - u_highlight),
                                u_highlight + 0.5 * u_softness * (1.0 - u_highlight), dot(N, H));
        I += u_light_ip[i] * (u_Kd * bands(NdotL) + u_Ks * spot);
    }
    frag_color = vec4(I, 1.0);
}
