// morph.cl: the geo-morph, a kinematic stream pass (no forces, no integration).
//
// Particles rest on a tessellated square; they morph onto the unit sphere and
// back. The read-only constant `rest` (packed (n,3) REAL) holds each
// particle's position on the flat square, x and y in [-1, 1]. Its square
// parameters are u = x + 1 in [0, 2] and v = y in [-1, 1], and the sphere
// parametrisation is
//     phi = (u - 1) * pi  (= x * pi),   theta = v * pi / 2  (= y * pi / 2)
//     s   = (cos theta cos phi, cos theta sin phi, sin theta).
// With blend = |mod(t, 2) - 1| (GLSL mod: t - 2 floor(t / 2)):
//     position = rest * blend + s * (1 - blend)
//     normal   = normalize((0, 0, 1) * blend + s * (1 - blend))
// so t = 0 is the flat square, t = 1 the sphere, t = 2 flat again. The blended
// normal is zero only at the south pole at blend = 1/2; there it is (0, 0, 1).
#include "common.h"

#define PI_R ((real)3.14159265358979323846)

__kernel void morph(const uint n,
                    __global const real *rest,
                    const real time,
                    __global real *position,
                    __global real *normal)
{
    const uint i = get_global_id(0);
    if (i >= n) return;

    const real3 q = LOAD3(rest, i);
    const real phi = q.x * PI_R;
    const real theta = q.y * (PI_R / (real)2);
    const real ct = cos(theta);
    const real3 s = (real3)(ct * cos(phi), ct * sin(phi), sin(theta));

    const real m = time - (real)2 * floor(time / (real)2);
    const real blend = fabs(m - (real)1);
    const real rest_w = (real)1 - blend;

    const real3 p = q * blend + s * rest_w;
    real3 nn = (real3)((real)0, (real)0, blend) + s * rest_w;
    const real len = sqrt(nn.x * nn.x + nn.y * nn.y + nn.z * nn.z);
    nn = len > (real)0 ? nn / len : (real3)((real)0, (real)0, (real)1);

    STORE3(p, position, i);
    STORE3(nn, normal, i);
}
