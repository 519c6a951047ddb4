"""The gimbal's fixed-base M, f and q'' as scalar arithmetic on 3-tuples: one source, two uses.

Plain Python as it stands (the benches' "scalar Python" right-hand side for scipy), and compiled
by numba when ``alternatives`` loads this file a second time and wraps every function in
``njit``: the same arithmetic, no heap allocation, Cholesky of the 3x3 by hand.
``P`` is the parameter vector of ``alternatives.pack_params`` (a list, tuple or float64 array).
"""

import math


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sc(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def lin(x0, x1, x2, s0, s1, s2):
    """s0*x0 + s1*x1 + s2*x2 for 3-vectors x (a matrix, columns x, times [s0, s1, s2])."""
    return (
        x0[0] * s0 + x1[0] * s1 + x2[0] * s2,
        x0[1] * s0 + x1[1] * s1 + x2[1] * s2,
        x0[2] * s0 + x1[2] * s1 + x2[2] * s2,
    )


def iw(P, o, c0, c1, c2, w):
    """R I R^T w, R with columns c0, c1, c2, I the 3x3 at P[o:o+9] (row-major)."""
    b0, b1, b2 = dot(c0, w), dot(c1, w), dot(c2, w)
    i0 = P[o + 0] * b0 + P[o + 1] * b1 + P[o + 2] * b2
    i1 = P[o + 3] * b0 + P[o + 4] * b1 + P[o + 5] * b2
    i2 = P[o + 6] * b0 + P[o + 7] * b1 + P[o + 8] * b2
    return lin(c0, c1, c2, i0, i1, i2)


def terms(P, q0, q1, q2, v0, v1, v2):
    """(M00, M01, M02, M11, M12, M22), (f0, f1, f2) at (q, q')."""
    m2, m3, mc, L1a, L1b, L2a, L2b, g, th = P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8]
    ct, st = math.cos(th), math.sin(th)
    H0 = (ct, 0.0, -st)
    H1 = (0.0, 1.0, 0.0)
    H2 = (st, 0.0, ct)
    cr, sr = math.cos(q0), math.sin(q0)
    cp, sp = math.cos(q1), math.sin(q1)
    cs, ss = math.cos(q2), math.sin(q2)
    A0 = add(sc(H0, cr), sc(H1, sr))
    A1 = add(sc(H0, -sr), sc(H1, cr))
    A2 = H2
    B0 = A0
    B1 = add(sc(A1, cp), sc(A2, sp))
    B2 = add(sc(A1, -sp), sc(A2, cp))
    C0 = add(sc(B0, cs), sc(B1, ss))
    C1 = add(sc(B0, -ss), sc(B1, cs))
    C2 = B2
    a1, a2, a3 = H2, A0, B2
    r2 = add(sc(A0, L1a), sc(A2, L1b))
    r3 = add(sc(B0, -L2a), sc(B2, -L2b))
    rc = lin(C0, C1, C2, P[9], P[10], P[11])
    r3c = add(r3, rc)
    r23c = add(r2, r3c)
    r23 = add(r2, r3)
    # linear Jacobian columns (zero columns omitted)
    j2_0 = cross(a1, r2)
    j3_0 = cross(a1, r23)
    j3_1 = cross(a2, r3)
    jc_0 = cross(a1, r23c)
    jc_1 = cross(a2, r3c)
    jc_2 = cross(a3, rc)
    # world inertias applied to the angular Jacobian columns
    I2a1 = iw(P, 12, A0, A1, A2, a1)
    I3a1 = iw(P, 21, B0, B1, B2, a1)
    I3a2 = iw(P, 21, B0, B1, B2, a2)
    Ica1 = iw(P, 30, C0, C1, C2, a1)
    Ica2 = iw(P, 30, C0, C1, C2, a2)
    Ica3 = iw(P, 30, C0, C1, C2, a3)
    M00 = (m2 * dot(j2_0, j2_0) + m3 * dot(j3_0, j3_0) + mc * dot(jc_0, jc_0)
           + dot(a1, I2a1) + dot(a1, I3a1) + dot(a1, Ica1))  # fmt: skip
    M01 = m3 * dot(j3_0, j3_1) + mc * dot(jc_0, jc_1) + dot(a1, I3a2) + dot(a1, Ica2)
    M02 = mc * dot(jc_0, jc_2) + dot(a1, Ica3)
    M11 = m3 * dot(j3_1, j3_1) + mc * dot(jc_1, jc_1) + dot(a2, I3a2) + dot(a2, Ica2)
    M12 = mc * dot(jc_1, jc_2) + dot(a2, Ica3)
    M22 = mc * dot(jc_2, jc_2) + dot(a3, Ica3)
    # bias accelerations (q'' = 0)
    wA = sc(a1, v0)
    a2v = sc(a2, v1)
    a3v = sc(a3, v2)
    wB = add(wA, a2v)
    wC = add(wB, a3v)
    alB = cross(wA, a2v)
    alC = add(alB, cross(wB, a3v))
    acc2 = cross(wA, cross(wA, r2))
    acc3 = add(acc2, add(cross(alB, r3), cross(wB, cross(wB, r3))))
    accc = add(acc3, add(cross(alC, rc), cross(wC, cross(wC, rc))))
    # linear "forces" m (a + g k) and Euler torques I al + w x I w
    F2 = sc((acc2[0], acc2[1], acc2[2] + g), m2)
    F3 = sc((acc3[0], acc3[1], acc3[2] + g), m3)
    Fc = sc((accc[0], accc[1], accc[2] + g), mc)
    T2 = cross(wA, iw(P, 12, A0, A1, A2, wA))
    T3 = add(iw(P, 21, B0, B1, B2, alB), cross(wB, iw(P, 21, B0, B1, B2, wB)))
    Tc = add(iw(P, 30, C0, C1, C2, alC), cross(wC, iw(P, 30, C0, C1, C2, wC)))
    T23c = add(T2, add(T3, Tc))
    T3c = add(T3, Tc)
    f0 = -(dot(j2_0, F2) + dot(j3_0, F3) + dot(jc_0, Fc) + dot(a1, T23c)) - P[39] * v0
    f1 = -(dot(j3_1, F3) + dot(jc_1, Fc) + dot(a2, T3c)) - P[40] * v1
    f2 = -(dot(jc_2, Fc) + dot(a3, Tc)) - P[41] * v2
    return (M00, M01, M02, M11, M12, M22), (f0, f1, f2)


def chol_solve(M, f):
    """M x = f for symmetric positive definite M (upper triangle as 6-tuple), by Cholesky."""
    l00 = math.sqrt(M[0])
    l10 = M[1] / l00
    l20 = M[2] / l00
    l11 = math.sqrt(M[3] - l10 * l10)
    l21 = (M[4] - l20 * l10) / l11
    l22 = math.sqrt(M[5] - l20 * l20 - l21 * l21)
    y0 = f[0] / l00
    y1 = (f[1] - l10 * y0) / l11
    y2 = (f[2] - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


def accel(P, q0, q1, q2, v0, v1, v2):
    """q'' = M^-1 f at (q, q'), a 3-tuple."""
    M, f = terms(P, q0, q1, q2, v0, v1, v2)
    return chol_solve(M, f)
