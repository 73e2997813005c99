// wave.cl: a circular sine wave sent out from a point through a sheet of
// particles; a kinematic stream pass (no forces, no integration).
//
// The read-only constant `rest` (packed (n,3) REAL) is each particle's rest
// position on the sheet; the sheet is displaced along +z. With r the distance
// in the xy-plane from the source (source_x, source_y), k = 2 pi / wavelength
// and the front at r = speed * time:
//     h(r, t) = amplitude * exp(-damping * r) * sin(k (r - speed t))  for r < speed t
//             = 0                                                    beyond the front
//     dh/dr   = amplitude * exp(-damping * r) * (k cos(.) - damping sin(.))
//     position = rest + (0, 0, h)
//     normal   = normalize(-dh/dx, -dh/dy, 1),  dh/dx = dh/dr * dx / r (0 at r = 0)
// h is continuous at the front (sin 0 = 0); its slope jumps there.
#include "common.h"

#define TWO_PI_R ((real)6.28318530717958647692)

__kernel void wave(const uint n,
                   __global const real *rest,
                   const real time,
                   const real amplitude,
                   const real wavelength,
                   const real speed,
                   const real damping,
                   const real source_x,
                   const real source_y,
                   __global real *position,
                   __global real *normal)
{
    const uint i = get_global_id(0);
    if (i >= n) return;

    const real3 q = LOAD3(rest, i);
    const real dx = q.x - source_x;
    const real dy = q.y - source_y;
    const real r = sqrt(dx * dx + dy * dy);
    const real k = TWO_PI_R / wavelength;
    const real front = speed * time;

    real h = (real)0;
    real dhdr = (real)0;
    if (r < front) {
        const real phase = k * (r - front);
        const real env = amplitude * exp(-damping * r);
        const real sp = sin(phase);
        const real cp = cos(phase);
        h = env * sp;
        dhdr = env * (k * cp - damping * sp);
    }
    real gx = (real)0;
    real gy = (real)0;
    if (r > (real)0) {
        gx = dhdr * dx / r;
        gy = dhdr * dy / r;
    }
    const real len = sqrt(gx * gx + gy * gy + (real)1);
    const real3 nn = (real3)(-gx / len, -gy / len, (real)1 / len);

    STORE3((real3)(q.x, q.y, q.z + h), position, i);
    STORE3(nn, normal, i);
}
