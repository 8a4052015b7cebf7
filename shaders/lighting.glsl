// The Phong reflection model, written once for the GPU; included by every
// program.  Its numpy twin is cpu_ref/lighting.py: the same names, the same
// order of operations.  The seed's equation 1.5 with its R.V choice, summed
// over point lights:
//
//     I = Ia*Ka + sum_i Ip_i * ( Kd*(N.L_i) + Ks*(R_i.V)^n )
//
// applied per channel: Ia, Ka, Kd, Ks and Ip_i are RGB; N.L_i and the specular
// power are computed once per light.
//
// Specialized by the loader's defines (the light count, the specular form, the
// terms the scene does not use), each listed with its meaning in gpu/programs.py's
// module docstring, "Interface of a program".
//
// Defined values: docs/conventions.md.  A light at the shaded point or in its
// tangent plane contributes nothing, the eye at the point gives no specular, a
// zero N no diffuse and no specular, and n = 0 gives 1 where R.V > 0.

uniform vec3 u_eye;  // eye position, world space
#if NUM_LIGHTS > 0
uniform vec3 u_light_position[NUM_LIGHTS];  // world space
uniform vec3 u_light_ip[NUM_LIGHTS];  // point light intensities Ip, RGB
#endif
uniform vec3 u_Ia;  // ambient intensity, RGB
uniform vec3 u_Ka;  // coefficients, RGB
uniform vec3 u_Kd;
uniform vec3 u_Ks;
uniform float u_n;  // specular exponent, >= 0

// A sum of unit vectors (L + V, interpolated normals) whose largest component
// is at most TINY is treated as zero: its direction would be float32 rounding
// (2^-22 is four float32 steps at 1).  A light within TINY times the points'
// magnitude (|light| + |P|) of P, or of its tangent plane, is at it or in it:
// four unit roundoffs, what float32 rounding of the points moves light - P by.
const float TINY = 2.384185791015625e-7;

// The largest |component|, the scale TINY is taken against.
float magnitude(vec3 v)
{
    return max(max(abs(v.x), abs(v.y)), abs(v.z));
}

// v divided by its largest component, then normalized (no square overflows or
// underflows in float32); vec3(0) when that component is <= limit.
vec3 unit_or_zero(vec3 v, float limit)
{
    float m = magnitude(v);
    if (!(m > limit))
        return vec3(0.0);
    v = v / m;
    return normalize(v);
}

// Interpolated unit normals made unit again; vec3(0) where they cancel.
vec3 interpolated_normal(vec3 v)
{
    return unit_or_zero(v, TINY);
}

// log(1 - d) for 0 <= d < 1 without the cancellation of forming 1 - d near 1.
// d < 1/4: -2 atanh(z), z = d / (2 - d) <= 1/7, its series to z^15 (truncation
// < 2e-15 relative), about 8 ULP in all; d >= 1/4: log(1 - d), 1 - d exact and
// |log| >= 0.28, so GLSL's log (3 ULP, 2^-21 absolute inside [0.5, 2]) gives
// <= 1.7e-6 relative.
float log1m(float d)
{
    if (d < 0.25) {
        float z = d / (2.0 - d);
        float z2 = z * z;
        float p = 1.0 / 15.0;
        p = p * z2 + 1.0 / 13.0;
        p = p * z2 + 1.0 / 11.0;
        p = p * z2 + 1.0 / 9.0;
        p = p * z2 + 1.0 / 7.0;
        p = p * z2 + 1.0 / 5.0;
        p = p * z2 + 1.0 / 3.0;
        p = p * z2 + 1.0;
        return -2.0 * z * p;
    }
    return log(1.0 - d);
}

// I (R, G, B) at world position P with unit world normal N; not clamped.
vec3 intensity(vec3 P, vec3 N)
{
    vec3 I = u_Ia * u_Ka;  // ambient term (eq. 1.4)
#if NUM_LIGHTS > 0 && !defined(AMBIENT_ONLY)
    // V = normalize(u_eye - P), scaled first; zero only with the eye exactly at P
    vec3 V = unit_or_zero(u_eye - P, 0.0);
    bool has_V = V != vec3(0.0);
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        // L = normalize(light - P), scaled first; a light at P contributes nothing:
        // within band of it, TINY times the points' magnitude, float32's rounding of them
        vec3 Q = u_light_position[i];
        float band = TINY * magnitude(Q) + TINY * magnitude(P);  // no overflow at float32's largest
        vec3 L = unit_or_zero(Q - P, band);
        if (L == vec3(0.0))
            continue;
        float NdotL = dot(N, L);
        // A light within band of the tangent plane, N.(light - P) <= band,
        // is in it: the side it is on would be rounding, and the specular, which does
        // not vanish as N.L -> 0+, would come and go with it.  Scaled as L is.
        float m = magnitude(Q - P);
        bool above = NdotL > 0.0 && dot(N, (Q - P) / m) > band / m;
        float specular = 0.0;
#ifndef NO_SPECULAR
        bool defined = has_V;  // the eye at P: no specular
#ifdef SPECULAR_BLINN
        // H = normalize(L + V); (N.H)^n, the seed's equation 1.7; L = -V: no specular
        vec3 H = unit_or_zero(L + V, TINY);
        defined = defined && H != vec3(0.0);
        vec3 D = N - H;  // 1 - N.H = |N - H|^2 / 2
        float s = max(dot(N, H), 0.0);
#else
        vec3 R = 2.0 * NdotL * N - L;  // mirror direction of L about N
        vec3 D = R - V;  // 1 - R.V = |R - V|^2 / 2
        float s = max(dot(R, V), 0.0);  // (R.V) clamped before the power (eq. 1.5)
#endif
        if (defined) {
#ifdef SPECULAR_NAIVE
            // pow(0, n) is undefined in GLSL; the limit for n > 0 is 0.
            specular = s > 0.0 ? pow(s, u_n) : 0.0;
#else
            float d = 0.5 * dot(D, D);
            // d >= 1 is R.V <= 0: no specular (the clamp); n = 0 gives 1 below
            specular = d < 1.0 ? exp(u_n * log1m(d)) : 0.0;
#endif
        }
#endif
#if defined(NO_DIFFUSE)
        vec3 lit = u_light_ip[i] * (u_Ks * specular);
#elif defined(NO_SPECULAR)
        vec3 lit = u_light_ip[i] * (u_Kd * NdotL);
#else
        vec3 lit = u_light_ip[i] * (u_Kd * NdotL + u_Ks * specular);
#endif
        // A light behind the surface, or in its plane, contributes neither diffuse nor specular.
        I += above ? lit : vec3(0.0);
    }
#endif  // AMBIENT_ONLY
    return I;
}
